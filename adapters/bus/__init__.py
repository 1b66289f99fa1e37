"""Zenoh bus adapter: sessions from config, QoS per contract, sequence stamps."""
from adapters.bus.config import BusConfig, BusConfigError, add_bus_arguments, bus_config_from_args, free_hub_port
from adapters.bus.session import Bus, BusConnectError, BusError, Counters, Publisher, RawSample, Received, Subscription
from adapters.bus.stamps import GapCounter, Stamp, parse_stamp

__all__ = [
    "BusConfig", "BusConfigError", "add_bus_arguments", "bus_config_from_args", "free_hub_port", "Bus", "BusConnectError",
    "BusError", "Counters", "Publisher", "RawSample", "Received", "Subscription", "GapCounter", "Stamp", "parse_stamp",
]
