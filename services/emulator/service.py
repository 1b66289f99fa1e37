"""The TurtleBot 4 emulator service (``python -m services.emulator``).

Plays a TurtleBot 4 on ROS 2 over Zenoh (see :mod:`services.emulator.emulator`):
``/cmd_vel`` in, ``/odom`` and ``/scan`` out, in either mapping. By default its
ROS side is a Zenoh router of its own on ``ros_listen``, like the robot's
rmw_zenohd or zenoh-bridge-ros2dds; the robot bridge connects to it exactly as
it would to a real robot. The pedestrians' ground truth goes onto the SPLC bus
(``splc/<robot>/peds/truth``, odom frame) for the tracker's evaluation, and so
does the goal (``splc/<robot>/goal``: the crowd world's robot goal seen from the
start, so that it follows from the world's settings rather than being typed twice).

With ``episode_mode`` it serves ``RunRequest``s on ``splc/<robot>/run/request``
(``splc trial``): the episodes of the request, each ended by the crowd world's
rules on ground truth, announced as ``EpisodeEvent``s on ``splc/<robot>/episodes``
and answered by a ``RunFinished`` on ``splc/<robot>/run``. A new episode's goal
(a new ``NavGoal.episode``, on which the policy re-anchors its frame) is published
only once the SPLC odometry shows the base back at its start, so that the policy
never anchors on the previous episode's last pose.
"""
from __future__ import annotations

import dataclasses
import threading
import time

import numpy as np

from adapters.bus import Bus, BusError, Received
from adapters.sim.lidar import LidarConfig
from adapters.turtlebot.cdr import ns_of_seconds
from contracts import EpisodeEvent, NavGoal, Odometry, Pedestrians, RunFinished, RunRequest, keys
from services.emulator.drive import BaseLimits
from services.emulator.emulator import EmulatorSettings, TurtleBotEmulator
from services.emulator.episodes import EpisodeRecord, GoalRecord, RunPlan
from services.robot.options import RosOptions
from services.runtime import ConfigError, Service, opt
from services.runtime.service import EXIT_BUS
from services.sim.world_options import WorldOptions
from splc_domain.robot_port import PedestrianReading
from splc_domain.crowd.seeds import TEST_SEED_OFFSET


@dataclasses.dataclass(frozen=True)
class EmulatorConfig(RosOptions, WorldOptions):
    ros_mode: str = opt("router", choices=("peer", "client", "router"))
    """Zenoh mode of the emulator's ROS-side session: router, like the robot's rmw_zenohd or zenoh-bridge-ros2dds."""
    ros_listen: tuple[str, ...] = ("tcp/127.0.0.1:7460",)
    """Where the emulated robot's zenoh router listens (empty, with ros_connect empty: publish on the SPLC bus itself)."""
    odom_hz: float = opt(20.0, ge=1, le=100)
    """/odom rate (the Create 3 publishes at 20 Hz)."""
    lidar_hz: float = opt(LidarConfig.rate_hz, ge=1, le=10)
    """/scan rate (RPLIDAR A1: 5.5 Hz)."""
    lidar_beams: int = opt(360, ge=1, le=8000)
    """Beams per scan (RPLIDAR A1: ~360)."""
    lidar_noise_m: float = opt(LidarConfig.noise_std, ge=0)
    """LiDAR range noise std, m."""
    max_linear: float = opt(0.306, gt=0, le=0.46)
    """Top speed of the base, m/s (Create 3: 0.306; 0.46 with safety_override full)."""
    max_angular: float = opt(1.9, gt=0, le=10)
    """Top yaw rate of the base, rad/s."""
    wheel_accel: float = opt(0.9, gt=0, le=10)
    """Wheel acceleration limit, m/s² (Create 3 wheel_accel_limit: 900 mm/s²)."""
    cmd_timeout_s: float = opt(0.5, gt=0, le=10)
    """Without a new /cmd_vel for this long the base brakes to zero (Create 3: ~0.5 s)."""
    seed_start: int = opt(TEST_SEED_OFFSET, ge=0)
    """Seed of the first crowd episode; episode k uses seed_start + k."""
    start_x: float | None = None
    """The robot's start (the odom origin) in the crowd world, x m (default: the profile's robot start)."""
    start_y: float | None = None
    """Start y in the crowd world, m (default: the profile's robot start)."""
    start_yaw: float | None = None
    """Start heading in the crowd world, rad (default: the profile's robot heading)."""
    publish_truth: bool = True
    """Publish the pedestrians' ground truth on splc/<robot>/peds/truth (odom frame)."""
    truth_hz: float = opt(10.0, ge=0.1, le=100)
    """Ground-truth rate."""
    laser_frame: str = "rplidar_link"
    """header.frame_id of /scan."""
    publish_goal: bool = True
    """Publish the crowd world's robot goal, seen from the start, on splc/<robot>/goal (odom frame, 1 Hz)."""
    episode_mode: bool = False
    """Serve RunRequests (splc trial): the world's robot follows the base, episodes end by the world's rules, then reset."""

    def settings(self) -> EmulatorSettings:
        world = self.crowd_config()
        starts = (self.start_x, self.start_y, self.start_yaw)
        if any(v is not None for v in starts) and any(v is None for v in starts):
            raise ConfigError("start_x: start_x, start_y and start_yaw go together")
        try:
            return EmulatorSettings(
                mapping=self.ros_mapping_config(), cmd_vel_type=self.cmd_vel_type, scan_topic=self.scan_topic,
                odom_topic=self.odom_topic, cmd_vel_topic=self.cmd_vel_topic,
                limits=BaseLimits(self.max_linear, self.max_angular, self.wheel_accel, cmd_timeout_s=self.cmd_timeout_s),
                odom_hz=self.odom_hz, lidar=LidarConfig(num_beams=self.lidar_beams, rate_hz=self.lidar_hz, noise_std=self.lidar_noise_m),
                world=world, seed_start=self.seed_start, origin=None if self.start_x is None else starts,  # type: ignore[arg-type]
                truth_hz=self.truth_hz, laser_frame=self.laser_frame, episode_mode=self.episode_mode)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None

    def validate(self) -> None:
        super().validate()
        self.settings()


class EmulatorService(Service[EmulatorConfig]):
    """Emulated TurtleBot 4 on ROS 2 over Zenoh: Create 3 base, RPLIDAR scans of an ORCA crowd."""

    kind = "emulator"
    Config = EmulatorConfig

    def setup(self) -> None:
        cfg = self.config
        ros_bus = cfg.ros_bus_config()
        self.ros_bus: Bus | None = None
        if ros_bus is not None:
            try:
                self.ros_bus = Bus.open(ros_bus)
            except BusError as exc:
                self.log.error("cannot open the emulated robot's zenoh session: %s", exc)
                raise SystemExit(EXIT_BUS) from None
        session = self.ros_bus.session if self.ros_bus is not None else self.bus.session
        self.truth_pub = self.bus.publisher(Pedestrians, keys.stream(cfg.robot, "peds/truth")) if cfg.publish_truth else None
        self.goal_pub = self.bus.publisher(NavGoal, keys.stream(cfg.robot, NavGoal.STREAM)) if cfg.publish_goal else None
        self.event_pub = self.bus.publisher(EpisodeEvent, keys.stream(cfg.robot, EpisodeEvent.STREAM))
        self.run_pub = self.bus.publisher(RunFinished, keys.stream(cfg.robot, RunFinished.STREAM))
        self._goal_lock = threading.Lock()
        self._goal: GoalRecord | None = None
        self._goal_sent = -1  # the episode whose goal went out
        self._odom_ns = 0  # the newest SPLC odometry's stamp
        self._run_id = ""  # the last run accepted
        self.emulator = TurtleBotEmulator(session, cfg.settings(), self._on_truth if cfg.publish_truth else None, self.log,
                                          on_episode=self._on_episode, on_run_finished=self._on_run_finished,
                                          on_goal=self._on_goal if cfg.publish_goal else None)
        if cfg.publish_goal:
            self.bus.subscribe(Odometry, keys.stream(cfg.robot, Odometry.STREAM), self._on_odom)
        if cfg.episode_mode:
            self.bus.subscribe(RunRequest, keys.stream(cfg.robot, RunRequest.STREAM), self._on_request)
        self.emulator.start()
        k = self.emulator.keys()
        self.message = f"{cfg.ros_mapping} mapping, {cfg.ros_mode} on {list(cfg.ros_listen) or list(cfg.ros_connect) or 'the SPLC bus'}"
        self.log.info("%s; cmd_vel %s, odom %s, scan %s", self.message, k["cmd_vel"], k["odom"], k["scan"])

    def _on_truth(self, p: PedestrianReading) -> None:
        assert self.truth_pub is not None
        n = len(p.ids)
        self.truth_pub.publish(Pedestrians(stamp_ns=ns_of_seconds(p.stamp_s), frame_id="odom", source="truth", ids=p.ids,
                                           position=p.position, velocity=p.velocity,
                                           covariance=np.zeros((n, 4, 4), dtype=np.float32), radius=p.radius))

    # -- goal: held until the SPLC odometry is the episode's ------------------------------
    def _on_goal(self, g: GoalRecord) -> None:
        with self._goal_lock:
            self._goal = g
            ready = self._odom_ns >= ns_of_seconds(g.since_s)
        if ready:
            self._publish_goal(g)

    def _on_odom(self, r: Received[Odometry]) -> None:
        with self._goal_lock:
            self._odom_ns = max(self._odom_ns, r.msg.stamp_ns)
            g = self._goal
            due = g is not None and g.episode != self._goal_sent and self._odom_ns >= ns_of_seconds(g.since_s)
        if due:
            assert g is not None
            self._publish_goal(g)

    def _publish_goal(self, g: GoalRecord) -> None:
        assert self.goal_pub is not None
        with self._goal_lock:  # two threads publish it: the emulator's (1 Hz) and the bus's (the first odometry)
            self._goal_sent = g.episode
            self.goal_pub.publish(NavGoal(stamp_ns=time.time_ns(), frame_id="odom", x=g.x, y=g.y, tolerance=g.tolerance,
                                          episode=g.episode))

    # -- runs ----------------------------------------------------------------------------
    def _on_request(self, r: Received[RunRequest]) -> None:
        q = r.msg
        if q.run_id == self._run_id:
            return  # a repeat: the requester sends again until it sees the first start
        try:
            plan = RunPlan(q.run_id, q.seed_start, q.episodes)
        except ValueError as exc:
            self.log.warning("run %s refused: %s", q.run_id, exc)
            return
        if self.emulator.request_run(plan):
            self._run_id = q.run_id
            self.log.info("run %s: %d episodes from seed %d", q.run_id, q.episodes, q.seed_start)
        else:
            self.log.warning("run %s refused: run %s is under way", q.run_id, self._run_id)

    def _on_episode(self, e: EpisodeRecord) -> None:
        self.event_pub.publish(EpisodeEvent(stamp_ns=time.time_ns(), event=e.event, slot=0, episode=e.episode, seed=e.seed,
                                            outcome=e.outcome, steps=e.steps, time_s=e.time_s, metrics=e.metrics))
        if e.event == "end":
            self.log.info("episode %d (seed %d): %s after %.2f s", e.episode, e.seed, e.outcome, e.time_s)

    def _on_run_finished(self, plan: RunPlan, episodes: int) -> None:
        self.run_pub.publish(RunFinished(stamp_ns=time.time_ns(), run_id=plan.run_id, episodes=episodes, transitions=0,
                                         reason="episodes"))

    def teardown(self) -> None:
        if hasattr(self, "emulator"):
            self.emulator.stop()
        if getattr(self, "ros_bus", None) is not None:
            self.ros_bus.close()  # type: ignore[union-attr]

    def detail(self) -> dict[str, float]:
        e = getattr(self, "emulator", None)
        if e is None:
            return {}
        d = e.drive
        return {**{k: float(v) for k, v in dataclasses.asdict(e.counters).items()},
                "cmd_rejected": float(e.cmd_rejected), "cmd_decode_errors": float(e.cmd_decode_errors),
                "cmd_over_limits": float(e.audit.over_limits), "cmd_over_speed": float(e.audit.over_speed),
                "cmd_over_angular": float(e.audit.over_angular), "cmd_over_accel": float(e.audit.over_accel),
                "cmd_stepped_to_zero": float(e.audit.stepped_to_zero),
                "x": d.x, "y": d.y, "yaw": d.yaw, "v": d.v, "w": d.w, "stamp_s": time.time()}
