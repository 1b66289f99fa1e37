"""The small framework every service uses: config, bus, health, counters, shutdown.

A service subclasses :class:`Service`, declares its ``Config`` dataclass and
implements ``setup`` (declare publishers and subscribers) and optionally ``run``
(a loop that checks ``self.stopping``). ``service_main`` is the entry point of
``python -m services.<name>``.
"""
from __future__ import annotations

import argparse
import faulthandler
import logging
import math
import os
import signal
import sys
import threading
import time
from typing import ClassVar, Generic, Sequence, TypeVar

import zenoh

from adapters.bus import Bus, BusConfig, BusConfigError, BusError, add_bus_arguments, bus_config_from_args
from contracts import ServiceStatus, keys
from services.runtime.config import ConfigError, ServiceConfig, add_config_arguments, config_from_args, load_file
from adapters.bus.config import bus_config_from_environ, bus_config_from_mapping

Cfg = TypeVar("Cfg", bound=ServiceConfig)
EXIT_CONFIG = 2
EXIT_BUS = 3


SIGNAL_POLL_S = 0.2
"""Longest time a stop signal may wait for its handler (``StopRequest``)."""


class StopRequest(threading.Event):
    """The stop flag: set from a signal handler without a lock, and waited on in slices of ``SIGNAL_POLL_S``.

    Two ways a service ignored SIGTERM for good, both found by ``splc bench faults`` (2 services in 32 launcher
    kills still running 5 s later, their stacks read with py-spy):

    * CPython runs a signal handler in the main thread only, between bytecodes. When the kernel delivers the
      signal to another thread (one of Zenoh's), a main thread blocked in an untimed ``Event.wait`` never wakes
      to run it. So every wait here is a timed one.
    * A handler that calls ``Event.set`` takes the event's lock; when the signal lands while the main thread
      holds that lock (inside ``wait`` or ``set``), the handler waits for itself. So the handler only writes a
      plain attribute (``request``), which ``is_set`` and ``wait`` read.
    """

    def __init__(self) -> None:
        super().__init__()
        self._requested = False

    def request(self) -> None:
        """From a signal handler: a plain write, no lock (the handler may have interrupted this flag's own)."""
        self._requested = True

    def is_set(self) -> bool:
        return self._requested or super().is_set()

    def wait(self, timeout: float | None = None) -> bool:
        deadline = None if timeout is None else time.monotonic() + timeout
        while not self.is_set():
            left = SIGNAL_POLL_S if deadline is None else min(SIGNAL_POLL_S, deadline - time.monotonic())
            if left <= 0:
                return False
            super().wait(left)
        return True


class Service(Generic[Cfg]):
    kind: ClassVar[str] = "service"
    Config: ClassVar[type[ServiceConfig]] = ServiceConfig
    description: ClassVar[str] = ""

    def __init__(self, config: Cfg, bus: Bus) -> None:
        self.config = config
        self.bus = bus
        self.name = config.name or self.kind
        self.log = logging.getLogger(f"splc.{self.name}")
        self.stopping = StopRequest()
        self.state = "starting"
        self.message = ""
        self.started = time.monotonic()

    # -- hooks ------------------------------------------------------------------------
    def setup(self) -> None:
        """Declare publishers, subscribers and queryables."""

    def run(self) -> None:
        """The service's main loop; the default waits for a stop request."""
        self.stopping.wait()

    def teardown(self) -> None:
        """Flush and release resources (called once, also after errors)."""

    def detail(self) -> dict[str, float]:
        """Service-specific figures for the status reply."""
        return {}

    # -- runtime ----------------------------------------------------------------------
    def stop(self) -> None:
        self.stopping.set()

    def status(self) -> ServiceStatus:
        c = self.bus.counters
        # a figure that is not finite (a percentile of nothing) is left out: the contract refuses NaN, and one bad
        # figure must not make the whole reply unencodable (the service would look unresponsive)
        detail = {k: v for k, v in self.detail().items() if math.isfinite(v)}
        return ServiceStatus(
            service=self.name, kind=self.kind, state=self.state, pid=os.getpid(),
            uptime_s=time.monotonic() - self.started, received=c.received, published=c.published,
            dropped=c.dropped, lost=c.lost,
            detail={"skipped": float(c.skipped), "handler_errors": float(c.handler_errors),
                    "invalid_stamps": float(c.invalid_stamps), "oversize": float(c.oversize),
                    "superseded": float(c.superseded), **detail,
                    **{f"publishes/{k}": 1.0 for k in sorted(self.bus.published_keys)},
                    **{f"subscribes/{k}": 1.0 for k in sorted(self.bus.subscribed_keys)}},
            message=self.message,
        )

    def _serve_status(self, query: zenoh.Query) -> None:
        query.reply(query.key_expr, self.status().encode())

    def start(self) -> None:
        """Set up, then announce health (the launcher waits for this token)."""
        self.bus.serve(keys.service_query(self.name, "status"), self._serve_status)
        self.setup()
        self.state = "ready"
        self.bus.declare_token(keys.health(self.name))
        self.log.info("ready (pid %d)", os.getpid())

    def execute(self) -> int:
        try:
            self.start()
            self.run()
            return 0
        finally:
            self.state = "stopping"
            try:
                self.teardown()
            finally:
                self.bus.close()


def build_parser(service_cls: type[Service]) -> argparse.ArgumentParser:  # type: ignore[type-arg]
    parser = argparse.ArgumentParser(
        prog=f"python -m services.{service_cls.kind}",
        description=service_cls.description or (service_cls.__doc__ or "").strip().splitlines()[0],
    )
    add_config_arguments(parser, service_cls.Config)
    add_bus_arguments(parser)
    return parser


STOP_GRACE_S = 15
"""A service asked to stop is gone this many seconds later at the latest: the launcher's own stop timeout
(``stop_timeout_s``), kept by the kernel too, for the service whose launcher is gone (``die_with_parent``)."""


def install_signal_handlers(stop: StopRequest) -> None:
    """SIGINT and SIGTERM request a clean stop (background shells ignore SIGINT: reset it).

    The first one also arms ``alarm(STOP_GRACE_S)`` with SIGALRM left at its default action: if the clean stop
    hangs (a wait that does not look at ``stop``, a stuck teardown), the kernel ends the process, with no need
    of the interpreter or of a launcher that may have been killed itself. A second before that, faulthandler
    writes every thread's stack to stderr (the service's log), so that a hung stop says where it hung. The
    handler takes no lock (``StopRequest``); a second signal while it runs only writes the flag again."""

    def handler(signum: int, _frame: object) -> None:
        first = not stop.is_set()
        stop.request()
        if first:
            signal.signal(signal.SIGALRM, signal.SIG_DFL)
            signal.alarm(STOP_GRACE_S)
            faulthandler.dump_traceback_later(STOP_GRACE_S - 1, exit=False)

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)


def setup_logging(level: str, name: str) -> None:
    logging.basicConfig(
        level=getattr(logging, level.upper()), stream=sys.stderr,
        format=f"%(asctime)s %(levelname)s [{name}] %(message)s", datefmt="%H:%M:%S",
    )


def service_main(service_cls: type[Service], argv: Sequence[str] | None = None) -> int:  # type: ignore[type-arg]
    """Entry point of ``python -m services.<name>``: parse, validate, run, exit code.

    The bus: the defaults with ``SPLC_HUB`` (read here, the process's one look at its environment), then the
    config file's ``bus`` table (how the launcher hands each service its bus), then the bus flags."""
    args = build_parser(service_cls).parse_args(argv)
    try:
        config = config_from_args(service_cls.Config, args)
        file_bus = load_file(args.config).get("bus", {}) if args.config else {}
        base = bus_config_from_mapping(file_bus, bus_config_from_environ(os.environ))
        bus_config: BusConfig = bus_config_from_args(args, base)
    except (ConfigError, BusConfigError) as exc:
        print(f"{service_cls.kind}: invalid configuration: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    setup_logging(config.log_level, config.name or service_cls.kind)
    try:
        bus = Bus.open(bus_config)
    except BusError as exc:
        logging.getLogger("splc").error("%s", exc)
        return EXIT_BUS
    service = service_cls(config, bus)
    install_signal_handlers(service.stopping)
    try:
        return service.execute()
    except ConfigError as exc:  # a setting that the data it meets refutes (a label file of another dataset): no retry helps
        print(f"{service_cls.kind}: invalid configuration: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    except KeyboardInterrupt:
        return 0
