"""Serves a Foxglove WebSocket (``foxglove.websocket.v1``) showing one robot's bus traffic, live.

The service subscribes to the robot's odometry, scan, pedestrians (truth and tracked), goal, policy
action and command, and to every service's health token, and logs each message into the channels of
:class:`adapters.foxglove.scene.FoxgloveScene`, which the Foxglove SDK's server sends to connected
clients (Foxglove's app, or any client of the protocol). It listens on 127.0.0.1 unless ``host`` says
otherwise. It only listens on the bus, with latest-only queues (a slow view drops, never blocks a
publisher), and shows at most ``max_rate_hz`` messages a second per stream, decoding only those.
"""
from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import foxglove

from adapters.bus import RawSample
from adapters.foxglove.scene import FoxgloveScene
from contracts import Contract, ContractError, LaserScan, NavGoal, Odometry, Pedestrians, PolicyAction, Qos, VelocityCommand, keys
from services.runtime import ConfigError, Service, ServiceConfig, opt
from splc_domain.crowd import CrowdConfig

LOOPBACK = ("127.0.0.1", "::1", "localhost")
HEALTH_EVERY_S = 1.0


@dataclasses.dataclass(frozen=True)
class ViewConfig(ServiceConfig):
    host: str = "127.0.0.1"
    """Address the Foxglove WebSocket listens on (loopback by default; set allow_remote to name another)."""
    allow_remote: bool = False
    """Needed to listen beyond loopback: the view has no authentication of its own."""
    port: int = opt(8765, ge=0, le=65535)
    """Foxglove WebSocket port (Foxglove's default 8765; 0: any free port, said in the status message)."""
    max_rate_hz: float = opt(15.0, gt=0)
    """Messages shown per second and stream at most: a viewer needs no more, and the view's CPU stays off the robot
    path's (odometry comes at 20 Hz, commands at 50; scans and tracks at 5.5 pass untouched)."""
    robot_radius: float = opt(CrowdConfig().robot_radius, gt=0)
    """Footprint radius drawn for the robot, m (the simulator's robot 0.3; a TurtleBot 4 about 0.17)."""

    def validate(self) -> None:
        if self.host not in LOOPBACK and not self.allow_remote:
            raise ConfigError(f"host: {self.host!r} is not loopback; set allow_remote = true to listen there")


class ViewService(Service[ViewConfig]):
    """A live Foxglove view of one robot's streams."""

    kind = "view"
    Config = ViewConfig

    def setup(self) -> None:
        cfg = self.config
        self.context = foxglove.Context()
        self.scene = FoxgloveScene(self.context, cfg.robot_radius)
        self.server = foxglove.start_server(name=f"splc view {cfg.robot}", host=cfg.host, port=cfg.port, context=self.context)
        self.port = self.server.port
        self.message = f"Foxglove WebSocket on ws://{cfg.host}:{self.port}"
        self.log.info("%s (open it in Foxglove: Open connection, Foxglove WebSocket)", self.message)
        self.shown = 0
        robot = cfg.robot
        self.skipped = self.malformed = 0
        self._next_ns: dict[str, int] = {}
        for contract, stream in ((Odometry, Odometry.STREAM), (LaserScan, LaserScan.STREAM), (NavGoal, NavGoal.STREAM),
                                 (PolicyAction, PolicyAction.STREAM), (VelocityCommand, VelocityCommand.STREAM),
                                 (Pedestrians, "peds/truth"), (Pedestrians, "peds/tracked")):
            # raw, with the latest-only queue: a message is decoded only if it is to be shown (max_rate_hz)
            self.bus.subscribe_raw(keys.stream(robot, stream), self._shower(contract), qos=Qos.LATEST, capacity=1,
                                   max_bytes=contract.MAX_BYTES)
        self.alive: dict[str, bool] = {}
        self._tokens = self.bus.watch_tokens(keys.HEALTH_ALL, self._on_token)

    def _shower(self, contract: type[Contract]) -> Callable[[RawSample], None]:
        period_ns = int(1e9 / self.config.max_rate_hz)

        def show(raw: RawSample) -> None:
            if raw.received_ns < self._next_ns.get(raw.key, 0):
                self.skipped += 1
                return
            self._next_ns[raw.key] = raw.received_ns + period_ns
            try:
                msg = contract.decode(raw.payload)
            except ContractError as exc:
                self.malformed += 1
                self.bus.ratelog.warning(f"bad:{raw.key}", "dropped malformed message on %s: %s", raw.key, exc)
                return
            self.scene.log(msg, time.time_ns())
            self.shown += 1

        return show

    def _on_token(self, key: str, alive: bool) -> None:
        service = keys.service_of_health_key(key)
        self.alive[service] = alive
        self.scene.log_health(service, alive, time.time_ns())

    def run(self) -> None:
        while not self.stopping.wait(HEALTH_EVERY_S):
            self.scene.log_health_summary(dict(self.alive), time.time_ns())

    def teardown(self) -> None:
        server = getattr(self, "server", None)
        if server is not None:
            server.stop()

    def detail(self) -> dict[str, float]:
        return {"port": float(getattr(self, "port", 0)), "shown": float(getattr(self, "shown", 0)),
                "skipped": float(getattr(self, "skipped", 0)), "malformed": float(getattr(self, "malformed", 0))}
