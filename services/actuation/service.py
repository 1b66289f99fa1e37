"""The actuation service: policy actions -> safe velocity commands on ``splc/<robot>/cmd_vel``.

Inputs: ``PolicyAction`` (``splc/<robot>/policy/action``), odometry, the
pedestrians (``peds/truth`` or ``peds/tracked``: for the stop radius and the
perception watchdog) and ``StopCommand`` on ``splc/control/<robot>/stop``.
A control loop at ``control_hz`` converts the newest action to a base twist
(:func:`splc_domain.control.action_to_twist`: unicycle directly, holonomic by
the heading controller on a differential drive, speeds scaled so policy 1 m/s
= ``max_linear``), runs the :class:`~splc_domain.control.SafetyGovernor`
(watchdog, NaN/Inf, speed and acceleration limits, stop radius, latched stop)
and publishes a ``VelocityCommand`` whose ``source`` is ``<name>:<reason>``.

**Timing.** Zero must be commanded within 300 ms of losing the policy or
fresh perception. With the defaults the command turns zero at most
``policy_timeout_s`` (0.2 s) + one control period (0.02 s) after the last
policy output, and ``perception_timeout_s`` (0.25 s) + 0.02 s after the
newest perception message. Perception age is by default the *older* of
receipt time and message stamp (``perception_clock = "stamp"``), so tracks
that arrive late count as stale ("no motion on stale tracks"); use
``receipt`` when the perception source's clock is not synchronised with this
machine. A stop command is handled at once (it wakes the loop), not at the
next tick.

**Publishing.** While moving, every cycle publishes. While the output is zero
it keeps publishing zeros for ``stop_pub_timeout_s`` and then goes quiet, as
Nav2's collision monitor and velocity smoother do, so that another commander
(teleoperation) may take over a stopped robot; the base's own command timeout
(Create 3: ~0.5 s) holds it at zero meanwhile. ``always_publish`` keeps the
zeros coming instead. On shutdown one zero is sent.
"""
from __future__ import annotations

import dataclasses
import math
import threading
import time

import numpy as np

from adapters.bus import Received
from contracts import Odometry, Pedestrians, PolicyAction, StopCommand, VelocityCommand, keys
from services.runtime import Service, ServiceConfig, opt
from splc_domain.control import (
    BASES,
    DIFF_DRIVE,
    HOLONOMIC,
    ZERO,
    GovernorConfig,
    SafetyGovernor,
    action_to_twist,
    clip_to_policy_box,
    nearest_clearance,
)
from splc_domain.robot_port import Twist2D

PERCEPTION_STREAMS = {"truth": "peds/truth", "tracker": "peds/tracked"}


@dataclasses.dataclass(frozen=True)
class ActuationConfig(ServiceConfig):
    perception: str = opt("truth", choices=tuple(PERCEPTION_STREAMS))
    """Pedestrians for the stop radius and the perception watchdog: ground truth (peds/truth) or the leg tracker (peds/tracked)."""
    base: str = opt(DIFF_DRIVE, choices=BASES)
    """diff_drive (TurtleBot 4 / Create 3, the simulator's unicycle robot) or holonomic (the simulator's reference robot)."""
    control_hz: float = opt(50.0, ge=5, le=200)
    """Control loop rate: one governor step and (while not quiet) one command per cycle."""
    max_linear: float = opt(0.306, gt=0, le=1.0)
    """Top speed, m/s (TurtleBot 4 / Create 3 without safety_override: 0.306); the policy's 1 m/s maps to it."""
    max_reverse: float = opt(0.0, ge=0, le=1.0)
    """Top reverse speed of a differential drive, m/s (0: never back up)."""
    max_angular: float = opt(1.9, gt=0, le=10)
    """Top yaw rate, rad/s."""
    max_linear_accel: float = opt(0.9, gt=0)
    """Linear acceleration limit, m/s^2 (Create 3 wheel_accel_limit: 0.9); safety stops are immediate."""
    max_angular_accel: float = opt(3.2, gt=0)
    """Yaw acceleration limit, rad/s^2 (Nav2 velocity smoother default)."""
    policy_max_speed: float = opt(1.0, gt=0)
    """Policy speed (m/s, policy units) that maps to max_linear: speeds are scaled by max_linear / policy_max_speed."""
    angular_scale: float = opt(1.0, gt=0)
    """Factor on the policy's omega (1: rad/s as the policy commands; max_linear/policy_max_speed keeps the path curvature)."""
    heading_gain: float = opt(2.0, gt=0)
    """Heading controller gain for holonomic actions on a differential drive, rad/s per rad of heading error."""
    policy_timeout_s: float = opt(0.2, gt=0)
    """Stop when the newest policy action was received longer ago than this, s."""
    perception_timeout_s: float = opt(0.25, gt=0)
    """Stop when the newest pedestrian message is older than this, s (5.5 Hz tracker: 0.18 s period)."""
    odometry_timeout_s: float = opt(0.25, gt=0)
    """Stop when the newest odometry is older than this, s."""
    perception_clock: str = opt("stamp", choices=("stamp", "receipt"))
    """Age of perception and odometry: stamp (older of stamp and receipt; clocks must agree) or receipt only."""
    stop_radius_m: float = opt(0.15, ge=0)
    """Stop while any pedestrian's clearance (gap between robot and pedestrian discs) is below this, m."""
    robot_radius_m: float = opt(0.3, gt=0)
    """Robot radius for the clearance, m (the simulator's 0.3; a TurtleBot 4 is 0.17)."""
    stop_pub_timeout_s: float = opt(1.0, ge=0)
    """Keep publishing zeros this long after the output became zero, then go quiet (Nav2 stop_pub_timeout)."""
    always_publish: bool = False
    """Publish every cycle, zeros included, instead of going quiet."""
    start_stopped: bool = False
    """Start with the stop latched: nothing moves until a StopCommand(stop=False) releases it."""

    def governor_config(self) -> GovernorConfig:
        return GovernorConfig(max_linear=self.max_linear, max_reverse=self.max_reverse, max_angular=self.max_angular,
                              max_linear_accel=self.max_linear_accel, max_angular_accel=self.max_angular_accel,
                              policy_timeout_s=self.policy_timeout_s, perception_timeout_s=self.perception_timeout_s,
                              odometry_timeout_s=self.odometry_timeout_s, stop_radius_m=self.stop_radius_m,
                              holonomic=self.base == HOLONOMIC, max_step_s=2.5 / self.control_hz)


class ActuationService(Service[ActuationConfig]):
    """Safety governor in front of the base: watchdog, limits, stop radius, stop command."""

    kind = "actuation"
    Config = ActuationConfig

    def setup(self) -> None:
        cfg = self.config
        self.governor = SafetyGovernor(cfg.governor_config())
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._action: tuple[PolicyAction, float] | None = None
        self._odom: tuple[Odometry, float] | None = None
        self._peds: tuple[Pedestrians, float] | None = None
        self._stop_latched = cfg.start_stopped
        self._zero_since: float | None = None
        self.published = 0
        self.out_of_range = 0
        self.stop_commands = 0
        self.releases = 0
        self.overruns = 0
        self.reanchors = 0
        self._wall_offset_ns = time.time_ns() - time.monotonic_ns()
        self.cycle_ms: list[float] = []
        self.reason = "starting"
        slack = 0.3 - (max(cfg.policy_timeout_s, cfg.perception_timeout_s) + 1.0 / cfg.control_hz)
        if slack < 0:
            self.log.warning("timeouts + one control period exceed 300 ms by %.0f ms: the watchdog target is missed",
                             -slack * 1e3)
        self.pub = self.bus.publisher(VelocityCommand, keys.stream(cfg.robot, VelocityCommand.STREAM))
        self.bus.subscribe(PolicyAction, keys.stream(cfg.robot, PolicyAction.STREAM), self._on_action)
        self.bus.subscribe(Odometry, keys.stream(cfg.robot, Odometry.STREAM), self._on_odom)
        self.bus.subscribe(Pedestrians, keys.stream(cfg.robot, PERCEPTION_STREAMS[cfg.perception]), self._on_peds)
        self.bus.subscribe(StopCommand, keys.stop(cfg.robot), self._on_stop)

    # -- inputs -----------------------------------------------------------------------
    def _effective_time(self, stamp_ns: int) -> float:
        """Monotonic time the message counts as from: receipt, minus its transport age when stamps are trusted."""
        rx = time.monotonic()
        if self.config.perception_clock == "stamp":
            rx -= max(0.0, time.time() - stamp_ns / 1e9)
        return rx

    def _on_action(self, r: Received[PolicyAction]) -> None:
        with self._lock:
            self._action = (r.msg, time.monotonic())
        if clip_to_policy_box(r.msg.action, r.msg.kinematics)[2]:
            self.out_of_range += 1  # counted per message; the conversion clips it into the policy's box

    def _on_odom(self, r: Received[Odometry]) -> None:
        t = self._effective_time(r.msg.stamp_ns)
        with self._lock:
            self._odom = (r.msg, t)

    def _on_peds(self, r: Received[Pedestrians]) -> None:
        t = self._effective_time(r.msg.stamp_ns)
        with self._lock:
            self._peds = (r.msg, t)

    def _on_stop(self, r: Received[StopCommand]) -> None:
        with self._lock:
            self._stop_latched = r.msg.stop
        if r.msg.stop:
            self.stop_commands += 1
        else:
            self.releases += 1
        self.log.info("%s (%s)", "stop latched" if r.msg.stop else "stop released", r.msg.reason or "no reason given")
        self._wake.set()

    # -- loop -------------------------------------------------------------------------
    def run(self) -> None:
        period = 1.0 / self.config.control_hz
        next_t = time.monotonic()
        while not self.stopping.is_set():
            t0 = time.perf_counter()
            self.cycle()
            self.cycle_ms.append((time.perf_counter() - t0) * 1e3)
            if len(self.cycle_ms) > 5000:
                del self.cycle_ms[:2500]
            next_t += period
            now = time.monotonic()
            if next_t < now - period:
                self.overruns += 1
                next_t = now
            if self._wake.wait(max(0.0, next_t - now)):
                self._wake.clear()

    def proposal(self, action: PolicyAction | None, odom: Odometry | None) -> Twist2D | None:
        """The base twist the newest policy action asks for (before the governor)."""
        cfg = self.config
        if action is None:
            return None
        yaw = odom.yaw if odom is not None else 0.0  # without odometry the governor stops anyway
        return action_to_twist(action.action, action.kinematics, yaw, base=cfg.base,
                               speed_scale=cfg.max_linear / cfg.policy_max_speed, angular_scale=cfg.angular_scale,
                               heading_gain=cfg.heading_gain, max_angular=cfg.max_angular)

    def cycle(self) -> tuple[Twist2D, str]:
        cfg = self.config
        with self._lock:
            action, odom, peds, latched = self._action, self._odom, self._peds, self._stop_latched
        mono_ns = time.monotonic_ns()
        now, stamp_ns = mono_ns / 1e9, self._stamp(mono_ns)
        proposed = self.proposal(action[0] if action else None, odom[0] if odom else None)
        clearance = math.inf
        if odom is not None and peds is not None:
            clearance = nearest_clearance((odom[0].x, odom[0].y), cfg.robot_radius_m, peds[0].position, peds[0].radius)
        with self._lock:
            twist, reason = self.governor.step(now, proposed, action[1] if action else None, peds[1] if peds else None,
                                               clearance, latched, last_odom_s=odom[1] if odom else None)
        if reason != self.reason:
            self.message = f"output: {reason}"
        self.reason = reason
        if twist != ZERO:
            self._zero_since = None
            self._publish(twist, reason, stamp_ns)
        else:
            if self._zero_since is None:
                self._zero_since = now
            if cfg.always_publish or now - self._zero_since <= cfg.stop_pub_timeout_s:
                self._publish(twist, reason, stamp_ns)
        return twist, reason

    def _stamp(self, mono_ns: int) -> int:
        """Wall-clock stamp of the governor's (monotonic) cycle time.

        Stamps advance exactly with the monotonic clock the governor limits
        acceleration by, so a consumer checking dv/dt on the stamps sees the
        same dt; the offset to the wall clock is re-anchored when it drifts by
        more than 5 ms (an NTP step), counted as ``clock_reanchors``.
        """
        wall = time.time_ns()
        stamp = mono_ns + self._wall_offset_ns
        if abs(wall - stamp) > 5_000_000:
            if self.published:
                self.reanchors += 1
            self._wall_offset_ns = wall - mono_ns
            stamp = wall
        return stamp

    def _publish(self, twist: Twist2D, reason: str, stamp_ns: int) -> None:
        self.pub.publish(VelocityCommand(stamp_ns=stamp_ns, linear_x=twist.linear_x, linear_y=twist.linear_y,
                                         angular_z=twist.angular_z, source=f"{self.name}:{reason}"))
        self.published += 1

    def teardown(self) -> None:
        pub = getattr(self, "pub", None)
        if pub is not None:
            try:
                self._publish(ZERO, "shutdown", time.time_ns())
            except Exception:
                pass

    def detail(self) -> dict[str, float]:
        gov = getattr(self, "governor", None)
        if gov is None:
            return {}
        with self._lock:
            counts = dict(gov.counts)
            last_stop = gov.last_stop
            latched = self._stop_latched
        lat = np.asarray(self.cycle_ms[-1000:] or [0.0])
        out = {k: float(v) for k, v in counts.items()}
        out.update({"published": float(self.published), "policy_out_of_range": float(self.out_of_range),
                    "stop_latched": float(latched), "stop_commands": float(self.stop_commands),
                    "stop_releases": float(self.releases), "overruns": float(self.overruns),
                    "clock_reanchors": float(self.reanchors),
                    "cycle_ms_p50": float(np.percentile(lat, 50)), "cycle_ms_p99": float(np.percentile(lat, 99))})
        if last_stop is not None:
            out["last_stop_base_time_s"] = last_stop.base_stop_time_s
            out["last_stop_base_distance_m"] = last_stop.base_stop_distance_m
        return out
