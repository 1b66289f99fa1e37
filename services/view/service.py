"""Serves a Foxglove WebSocket (``foxglove.websocket.v1``) showing one robot's bus traffic, live.

The service subscribes to the robot's odometry, scan, pedestrians (truth and tracked), goal, policy
action and command, and to every service's health token, and logs each message into the channels of
:class:`adapters.foxglove.scene.FoxgloveScene`, which the Foxglove SDK's server sends to connected
clients (Foxglove's app, or any client of the protocol). It listens on 127.0.0.1 unless ``host`` says
otherwise. It only listens on the bus: its subscribers run on the bus's own worker threads, so the
robot path never waits for it (the latest-QoS streams drop for a slow subscriber, never block).
"""
from __future__ import annotations

import dataclasses
import time

import foxglove

from adapters.bus import Received
from adapters.foxglove.scene import FoxgloveScene
from contracts import LaserScan, NavGoal, Odometry, Pedestrians, PolicyAction, VelocityCommand, keys
from services.runtime import ConfigError, Service, ServiceConfig, opt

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
    robot_radius: float = opt(0.3, gt=0)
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
        for contract, stream in ((Odometry, Odometry.STREAM), (LaserScan, LaserScan.STREAM), (NavGoal, NavGoal.STREAM),
                                 (PolicyAction, PolicyAction.STREAM), (VelocityCommand, VelocityCommand.STREAM),
                                 (Pedestrians, "peds/truth"), (Pedestrians, "peds/tracked")):
            self.bus.subscribe(contract, keys.stream(robot, stream), self._show)
        self.alive: dict[str, bool] = {}
        self._tokens = self.bus.watch_tokens(keys.HEALTH_ALL, self._on_token)

    def _show(self, r: Received[object]) -> None:
        self.scene.log(r.msg, time.time_ns())
        self.shown += 1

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
                "clients": float(getattr(self, "server", None) is not None)}
