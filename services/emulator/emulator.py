"""A TurtleBot 4 on ROS 2 over Zenoh, emulated: /cmd_vel in, /odom and /scan out, pedestrians from a crowd world.

What it does, on one thread:

* **/cmd_vel** (Twist or TwistStamped, per setting) is decoded on Zenoh's
  callback thread. Under the rmw_zenoh mapping a sample without a valid
  33-byte attachment is dropped, as rmw_zenoh does (``cmd_rejected``).
* **Base**: a Create 3-like differential drive (:mod:`services.emulator.drive`)
  integrates the newest command with its speed and acceleration limits; after
  ``cmd_timeout_s`` without a command it brakes to zero. **/odom**
  (nav_msgs/Odometry, ``odom`` -> ``base_link``, twist in ``base_link``) is
  published at ``odom_hz``; the odometry is exact (no drift).
* **Crowd**: a :class:`~splc_domain.crowd.CrowdWorld` (ORCA pedestrians) is
  stepped at its own ``dt`` in real time and restarted with the next seed when
  its episode times out. The crowd world's robot follows the base
  (:meth:`~splc_domain.crowd.CrowdWorld.follow`: its pose and velocity each
  world step), so pedestrians that see it (``robot_visible``) react to where
  it really is; outside a run its outcomes are ignored.
* **Episodes** (``episode_mode``): a run
  (:meth:`TurtleBotEmulator.request_run`) plays its episodes one after the
  other, each ended by the world's own rules on that ground truth (collision,
  success, timeout); at an end the base goes back to its start (odometry back
  to the origin) and the crowd restarts with the next seed. Between runs
  there is no goal, so the robot path keeps the robot still.
* **Goal**: the world's robot goal seen from the start pose, in the odom frame
  (:attr:`EmulatorSettings.goal_odom`), handed to ``on_goal`` at 1 Hz and at
  each episode's start.
* **/scan** (sensor_msgs/LaserScan, RPLIDAR A1-like: 360 beams at 5.5 Hz,
  0.15-12 m, +inf for no return) is rendered at the robot's current pose, each
  pedestrian as two swinging legs (:mod:`adapters.sim.gait`,
  :func:`adapters.sim.lidar.render_scan`), moved along its velocity since the
  last world step.

Frames: the odom frame starts at the robot's start pose; ``origin`` is that
pose in the crowd world (default: the world's robot start and heading, e.g.
(0, -4) facing +y in the reference profile, so the crowd crosses in front of
the robot). Ground truth handed to ``on_truth`` is in the odom frame.
"""
from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import zenoh

from adapters.sim.gait import DEFAULT_GAIT, GaitConfig, advance_phase, initial_phase, leg_circles, leg_positions, walking_heading
from adapters.sim.lidar import LidarConfig, render_scan
from adapters.turtlebot.cdr import CMD_VEL_TYPES, LASER_SCAN, ODOMETRY, RosCodec, ns_of_seconds
from adapters.turtlebot.link import RosPublisher, RosSubscriber
from adapters.turtlebot.ros_keys import RmwAttachment, RosMapping
from services.emulator.drive import BaseLimits, CommandAudit, DiffDrive
from services.emulator.episodes import EpisodeRecord, EpisodeTally, GoalRecord, RunPlan
from splc_domain.crowd import DEFAULT_PROFILE, CrowdConfig, CrowdWorld, Outcome, WorldStep, get_profile
from splc_domain.robot_port import OdometryReading, PedestrianReading, ScanReading, Twist2D
from splc_domain.crowd.seeds import TEST_SEED_OFFSET

TruthCallback = Callable[[PedestrianReading], None]
EpisodeCallback = Callable[[EpisodeRecord], None]
RunCallback = Callable[[RunPlan, int], None]
GoalCallback = Callable[[GoalRecord], None]


GOAL_PERIOD_S = 1.0
"""The goal is repeated this often, so that a late joiner (a restarted policy) gets it."""


def _default_world() -> CrowdConfig:
    return get_profile(DEFAULT_PROFILE)


@dataclass(frozen=True)
class EmulatorSettings:
    """Everything the emulator needs; the service builds it from its config."""

    mapping: RosMapping = field(default_factory=RosMapping)
    cmd_vel_type: str = "Twist"
    scan_topic: str = "/scan"
    odom_topic: str = "/odom"
    cmd_vel_topic: str = "/cmd_vel"
    limits: BaseLimits = field(default_factory=BaseLimits)
    odom_hz: float = 20.0
    lidar: LidarConfig = field(default_factory=LidarConfig)
    world: CrowdConfig = field(default_factory=_default_world)
    seed_start: int = TEST_SEED_OFFSET
    origin: tuple[float, float, float] | None = None
    odom_frame: str = "odom"
    base_frame: str = "base_link"
    laser_frame: str = "rplidar_link"
    truth_hz: float = 10.0
    noise_seed: int = 0
    gait: GaitConfig = DEFAULT_GAIT
    episode_mode: bool = False

    def __post_init__(self) -> None:
        if self.cmd_vel_type not in CMD_VEL_TYPES:
            raise ValueError(f"cmd_vel_type: {self.cmd_vel_type!r} is not one of {list(CMD_VEL_TYPES)}")
        if not 1.0 <= self.odom_hz <= 100.0:
            raise ValueError(f"odom_hz: must be within 1..100, got {self.odom_hz!r}")
        if not 0.1 <= self.truth_hz <= 100.0:
            raise ValueError(f"truth_hz: must be within 0.1..100, got {self.truth_hz!r}")

    @property
    def origin_pose(self) -> tuple[float, float, float]:
        if self.origin is not None:
            return float(self.origin[0]), float(self.origin[1]), float(self.origin[2])
        sx, sy = self.world.robot_start_xy
        return sx, sy, float(self.world.robot_heading)

    @property
    def goal_odom(self) -> tuple[float, float]:
        """The crowd world's robot goal in the odom frame (seen from the start pose)."""
        ox, oy, oyaw = self.origin_pose
        gx, gy = self.world.robot_goal_xy
        c, s = math.cos(oyaw), math.sin(oyaw)
        dx, dy = gx - ox, gy - oy
        return _snap(c * dx + s * dy), _snap(-s * dx + c * dy)

    @property
    def goal_tolerance(self) -> float:
        """The NavGoal's tolerance: half the world's success radius (its robot radius), because the policy service
        stops the robot within the tolerance and the world must still see it arrive."""
        return self.world.robot_radius / 2.0


def _snap(v: float) -> float:
    """Round off the float dust of a quarter-turn (cos(pi/2) = 6e-17), so a goal 8 m ahead reads (8.0, 0.0)."""
    return round(v, 9) + 0.0


@dataclass
class EmulatorCounters:
    cmd_received: int = 0
    cmd_timeouts: int = 0
    odom_published: int = 0
    scans_published: int = 0
    truth_published: int = 0
    world_steps: int = 0
    episodes: int = 1
    runs: int = 0
    runs_refused: int = 0
    episodes_ended: int = 0


class TurtleBotEmulator:
    """See the module docstring. ``start()`` declares the topics and starts the thread; ``stop()`` ends both."""

    def __init__(self, session: zenoh.Session, settings: EmulatorSettings = EmulatorSettings(),
                 on_truth: TruthCallback | None = None, log: logging.Logger | None = None, *,
                 on_episode: EpisodeCallback | None = None, on_run_finished: RunCallback | None = None,
                 on_goal: GoalCallback | None = None) -> None:
        self.session, self.settings, self.on_truth = session, settings, on_truth
        self.on_episode, self.on_run_finished, self.on_goal = on_episode, on_run_finished, on_goal
        self.log = log or logging.getLogger("splc.emulator")
        self.codec = RosCodec(settings.mapping.distro)
        self.drive = DiffDrive(settings.limits)
        self.audit = CommandAudit(settings.limits)
        self.counters = EmulatorCounters()
        self._pending: RunPlan | None = None  # a requested run, taken up at the next world step
        self._plan: RunPlan | None = None  # the run under way
        self._tally: EpisodeTally | None = None  # its episode under way
        self.goal_episode = 0
        self._goal_since_s = 0.0
        self.episode = 0
        self.world = CrowdWorld(settings.world, settings.seed_start)
        scratch = CrowdWorld(settings.world, settings.seed_start)  # compile the kernels now, not in the first tick
        scratch.step(np.zeros(2))
        scratch.observe()
        self._rng = np.random.default_rng(settings.noise_seed)
        self._phase = initial_phase(settings.world.num_peds, self._rng)
        self._heading = walking_heading(self.world.ped_velocities)
        self._cmd = Twist2D.zero()
        self._cmd_time = -math.inf
        self._timed_out = True
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._cmd_sub: RosSubscriber | None = None
        self._odom_pub: RosPublisher | None = None
        self._scan_pub: RosPublisher | None = None
        self._world_time = 0.0
        self._offset = time.time() - time.monotonic()

    # -- lifecycle ------------------------------------------------------------------
    def start(self) -> None:
        s = self.settings
        self._odom_pub = RosPublisher(self.session, s.mapping, s.odom_topic, ODOMETRY)
        self._scan_pub = RosPublisher(self.session, s.mapping, s.scan_topic, LASER_SCAN)
        self._cmd_sub = RosSubscriber(self.session, s.mapping, s.cmd_vel_topic, CMD_VEL_TYPES[s.cmd_vel_type], self._on_cmd,
                                      strict=True)
        self._thread = threading.Thread(target=self._run, name="tb4-emulator", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        for item in (self._cmd_sub, self._odom_pub, self._scan_pub):
            if item is not None:
                item.close()

    def keys(self) -> dict[str, str]:
        return {"cmd_vel": self._cmd_sub.key if self._cmd_sub else "", "odom": self._odom_pub.key if self._odom_pub else "",
                "scan": self._scan_pub.key if self._scan_pub else ""}

    @property
    def cmd_rejected(self) -> int:
        """cmd_vel samples dropped for a missing or malformed attachment (rmw_zenoh)."""
        return self._cmd_sub.counters.rejected if self._cmd_sub else 0

    @property
    def cmd_decode_errors(self) -> int:
        return self._cmd_sub.counters.errors if self._cmd_sub else 0

    # -- commands -------------------------------------------------------------------
    def _on_cmd(self, payload: bytes, _att: RmwAttachment | None, _rx: int) -> None:
        twist = self.codec.decode_twist(payload, CMD_VEL_TYPES[self.settings.cmd_vel_type])
        with self._lock:
            self._cmd, self._cmd_time = twist, time.monotonic()
            self.audit.check(twist.linear_x, twist.angular_z, self._cmd_time)
            self.counters.cmd_received += 1

    # -- runs (episode mode) ----------------------------------------------------------
    def request_run(self, plan: RunPlan) -> bool:
        """Play ``plan`` from the next world step; False (refused) while another run is requested or under way."""
        if not self.settings.episode_mode:
            raise RuntimeError("request_run needs episode_mode")
        with self._lock:
            if self._pending is not None or self._plan is not None:
                self.counters.runs_refused += 1
                return False
            self._pending = plan
        return True

    def goal(self) -> GoalRecord | None:
        """The goal of the episode under way (None in episode mode between runs: nothing to drive to)."""
        if self.settings.episode_mode and self._tally is None:
            return None
        gx, gy = self.settings.goal_odom
        return GoalRecord(gx, gy, self.settings.goal_tolerance, self.goal_episode, self._goal_since_s)

    def _target(self, now: float) -> Twist2D:
        with self._lock:
            cmd, age = self._cmd, now - self._cmd_time
        if age <= self.settings.limits.cmd_timeout_s:
            self._timed_out = False
            return cmd
        if not self._timed_out:
            self._timed_out = True
            self.counters.cmd_timeouts += 1
        return Twist2D.zero()

    # -- geometry -------------------------------------------------------------------
    def world_pose(self) -> np.ndarray:
        """The emulated robot's pose (x, y, yaw) in the crowd world."""
        ox, oy, oyaw = self.settings.origin_pose
        c, s = math.cos(oyaw), math.sin(oyaw)
        d = self.drive
        return np.array([ox + c * d.x - s * d.y, oy + s * d.x + c * d.y, oyaw + d.yaw])

    def odometry(self, stamp_s: float) -> OdometryReading:
        d = self.drive
        return OdometryReading(stamp_s, d.x, d.y, d.yaw, d.v, 0.0, d.w)

    def _peds_now(self, now: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        tau = min(max(now - self._world_time, 0.0), self.settings.world.dt)
        vel = self.world.ped_velocities.copy()
        return self.world.ped_positions + vel * tau, vel, advance_phase(self._phase, vel, tau, self.settings.gait)

    def render(self, now: float) -> ScanReading:
        pos, vel, phase = self._peds_now(now)
        legs = leg_positions(pos, vel, phase, self._heading, self.settings.gait)
        xy, r = leg_circles(legs, self.settings.gait)
        lc = self.settings.lidar
        ranges = render_scan(lc, self.world_pose(), xy, r, None, self._rng if lc.noise_std > 0 else None)
        return ScanReading(now + self._offset, lc.angle_min, lc.angle_increment, lc.range_min, lc.range_max, lc.scan_time, ranges)

    def truth(self, now: float) -> PedestrianReading:
        """Pedestrians in the odom frame."""
        pos, vel, _ = self._peds_now(now)
        ox, oy, oyaw = self.settings.origin_pose
        c, s = math.cos(oyaw), math.sin(oyaw)
        rot = np.array([[c, s], [-s, c]])  # world -> odom
        n = len(pos)
        return PedestrianReading(now + self._offset, np.arange(n, dtype=np.int32), (pos - [ox, oy]) @ rot.T, vel @ rot.T,
                                 np.full(n, self.settings.world.ped_radius, dtype=np.float32))

    # -- loop -----------------------------------------------------------------------
    def _step_world(self, now: float | None = None) -> None:
        now = time.monotonic() if now is None else now
        result = self._step_following(now)
        if self._tally is not None:
            self._tally.add_step(result)
            if result.done:
                self._end_episode(result, now)
        elif result.done and result.outcome == Outcome.TIMEOUT:  # no run: the crowd plays on, the robot's outcomes ignored
            self.episode += 1
            self._restart_crowd(self.settings.seed_start + self.episode)

    def _walk(self) -> None:
        """Count the world step and move the legs along it."""
        self.counters.world_steps += 1
        self._phase = advance_phase(self._phase, self.world.ped_velocities, self.settings.world.dt, self.settings.gait)
        self._heading = walking_heading(self.world.ped_velocities, self._heading, self.settings.gait)

    def _restart_crowd(self, seed: int) -> None:
        self.counters.episodes += 1
        self.world.reset(seed)
        self._phase = initial_phase(self.settings.world.num_peds, self._rng)
        self._heading = walking_heading(self.world.ped_velocities)

    def _step_following(self, now: float) -> WorldStep:
        with self._lock:
            plan, self._pending = self._pending, None
            if plan is not None:
                self._plan = plan
        if plan is not None:
            self.counters.runs += 1
            self._begin_episode(0, now)
        pose, d = self.world_pose(), self.drive
        result = self.world.follow(pose[:2], (d.v * math.cos(pose[2]), d.v * math.sin(pose[2])), float(pose[2]), d.w)
        self._walk()
        return result

    def _begin_episode(self, k: int, now: float) -> None:
        assert self._plan is not None
        self._restart_crowd(self._plan.seed(k))
        self.drive.reset()  # back at the start: odometry at the origin
        with self._lock:
            commands, over, to_zero = self.counters.cmd_received, self.audit.over_limits, self.audit.stepped_to_zero
        self._tally = EpisodeTally(k, self._plan.seed(k), commands, over, to_zero)
        self.goal_episode += 1
        self._goal_since_s = now + self._offset
        if self.on_episode is not None:
            self.on_episode(self._tally.start())
        self._do("goal", now)

    def _end_episode(self, result: WorldStep, now: float) -> None:
        tally, plan = self._tally, self._plan
        assert tally is not None and plan is not None
        pose = self.world_pose()
        gx, gy = self.world.robot_goal
        with self._lock:
            commands, over, to_zero = self.counters.cmd_received, self.audit.over_limits, self.audit.stepped_to_zero
        record = tally.end(result, self.world.step_index, self.world.global_time, math.hypot(pose[0] - gx, pose[1] - gy),
                           commands, over, to_zero)
        self.counters.episodes_ended += 1
        if self.on_episode is not None:
            self.on_episode(record)
        if tally.episode + 1 < plan.episodes:
            self._begin_episode(tally.episode + 1, now)
            return
        self._tally = None
        with self._lock:
            self._plan = None
        if self.on_run_finished is not None:
            self.on_run_finished(plan, tally.episode + 1)

    def _run(self) -> None:
        s = self.settings
        periods = {"world": s.world.dt, "odom": 1.0 / s.odom_hz, "scan": s.lidar.scan_time, "truth": 1.0 / s.truth_hz,
                   "goal": GOAL_PERIOD_S}
        start = time.monotonic()
        due = {k: start for k in periods}
        due["world"] = start + s.world.dt
        self._world_time = last = start
        while not self._stop.is_set():
            now = time.monotonic()
            target = self._target(now)
            x0, y0 = self.drive.x, self.drive.y
            self.drive.step(target.linear_x, target.angular_z, min(now - last, 0.25))
            if self._tally is not None:
                self._tally.add_path(math.hypot(self.drive.x - x0, self.drive.y - y0))
            last = now
            for what in periods:  # the world first: an odometry due with a reset goes out from the origin
                if now < due[what]:
                    continue
                try:
                    self._do(what, now)
                except zenoh.ZError:
                    if self._stop.is_set():
                        return
                    raise
                except Exception as exc:  # keep the robot alive; the counters show it
                    self.log.warning("emulator %s failed: %r", what, exc)
                due[what] += periods[what]
                if due[what] < now - periods[what]:  # far behind (a stall): do not burst to catch up
                    due[what] = now + periods[what]
            self._stop.wait(max(0.0, min(due.values()) - time.monotonic()))

    def _do(self, what: str, now: float) -> None:
        s = self.settings
        if what == "world":
            self._step_world(now)
            self._world_time = now
        elif what == "odom":
            stamp = now + self._offset
            assert self._odom_pub is not None
            self._odom_pub.put(self.codec.encode_odometry(self.odometry(stamp), s.odom_frame, s.base_frame), ns_of_seconds(stamp))
            self.counters.odom_published += 1
        elif what == "scan":
            scan = self.render(now)
            assert self._scan_pub is not None
            self._scan_pub.put(self.codec.encode_scan(scan, s.laser_frame, s.lidar.time_increment), ns_of_seconds(scan.stamp_s))
            self.counters.scans_published += 1
        elif what == "truth" and self.on_truth is not None:
            self.on_truth(self.truth(now))
            self.counters.truth_published += 1
        elif what == "goal" and self.on_goal is not None:
            goal = self.goal()
            if goal is not None:
                self.on_goal(goal)
