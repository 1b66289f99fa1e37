"""The actuation service: policy actions -> safe velocity commands on ``splc/<robot>/cmd_vel``.

Inputs: ``PolicyAction`` (``splc/<robot>/policy/action``), odometry, the
pedestrians (``peds/truth`` or ``peds/tracked``: for the stop radius and the
perception watchdog) and ``StopCommand`` on ``splc/control/<robot>/stop``.
A cycle converts the newest action to a base twist
(:func:`splc_domain.control.action_to_twist`: unicycle directly, holonomic by
the heading controller on a differential drive, speeds scaled so policy 1 m/s
= ``max_linear``), runs the :class:`~splc_domain.control.SafetyGovernor`
(watchdog, NaN/Inf, speed and acceleration limits, stop radius, latched stop)
and publishes a ``VelocityCommand`` whose ``source`` is ``<name>:<reason>``.

**Cycles.** One worker thread (the service's loop) runs every cycle, so the
governor's state is never updated by two cycles at once (``cycle`` also holds
a lock of its own, for callers outside the loop). A cycle runs

* on the **tick**, at a fixed ``control_hz`` (50 Hz): the watchdog and steady
  republishing, whatever arrives or not;
* on a **new, valid PolicyAction** (``react_to_actions``, default on): at
  once, so the action reaches ``cmd_vel`` without waiting up to a period for
  the next tick. "Valid" is two finite components and a known kinematics (an
  invalid one is still stored, and the next tick's governor rejects it);
  "new" is not an exact repeat of the previous action. These cycles are
  **rate-limited**: at most one per ``action_min_interval_s`` (10 ms). An
  action arriving sooner waits for the next tick or the end of the interval,
  whichever comes first, and is counted in ``actions_rate_limited``; every
  action that did not get a cycle of its own (a newer one arrived first, or
  a tick or stop cycle took it) is counted in ``actions_coalesced``. So a
  hostile publisher at 1 kHz gets the base at most ``control_hz + 1 /
  action_min_interval_s`` commands per second (150 Hz with the defaults).
  The tick's phase is not moved by the other cycles;
* on a **StopCommand** (stop or release): at once.

Every cycle applies every rule. The acceleration limit is against the
previous cycle's output over the real (monotonic) time since that cycle,
which is the previous *published* command whenever that one was non-zero
(only zeros go unpublished, see below), and the command's stamp is that same
monotonic time, so extra cycles between ticks share the bound rather than
add to it: over any interval the change is at most ``max_linear_accel``
times its length, whatever the number of commands in it.

**Timing.** Zero must be commanded within 300 ms of losing the policy or
fresh perception. With the defaults the command turns zero at most
``policy_timeout_s`` (0.2 s) + one control period (0.02 s) after the last
policy output, and ``perception_timeout_s`` (0.25 s) + 0.02 s after the
newest perception message. Perception age is by default the *older* of
receipt time and message stamp (``perception_clock = "stamp"``), so tracks
that arrive late count as stale ("no motion on stale tracks"); use
``receipt`` when the perception source's clock is not synchronised with this
machine.

**Publishing.** Every cycle, whatever started it, follows the same rules.
While moving, every cycle publishes. While the output is zero it keeps
publishing zeros for ``stop_pub_timeout_s`` and then goes quiet, as Nav2's
collision monitor and velocity smoother do, so that another commander
(teleoperation) may take over a stopped robot; the base's own command timeout
(Create 3: ~0.5 s) holds it at zero meanwhile. ``always_publish`` keeps the
zeros coming instead. On shutdown one zero is sent.
"""
from __future__ import annotations

import dataclasses
import math
import threading
import time
from collections import deque

import numpy as np

from adapters.bus import Received
from contracts import Odometry, Pedestrians, PolicyAction, StopCommand, VelocityCommand, keys
from services.runtime import Service, ServiceConfig, opt
from splc_domain.control import (
    BASES,
    DIFF_DRIVE,
    HOLONOMIC,
    KINEMATICS,
    ZERO,
    GovernorConfig,
    SafetyGovernor,
    action_to_twist,
    clip_to_policy_box,
    nearest_clearance,
)
from splc_domain.robot_port import Twist2D
from splc_domain import turtlebot4 as tb4

PERCEPTION_STREAMS = {"truth": "peds/truth", "tracker": "peds/tracked"}
TICK, ACTION, STOP = "tick", "action", "stop"
"""What started a cycle: the control loop's timer, a new policy action, a stop command (or release)."""
TRIGGERS = (TICK, ACTION, STOP)


@dataclasses.dataclass(frozen=True)
class ActuationConfig(ServiceConfig):
    perception: str = opt("truth", choices=tuple(PERCEPTION_STREAMS))
    """Pedestrians for the stop radius and the perception watchdog: ground truth (peds/truth) or the leg tracker (peds/tracked)."""
    base: str = opt(DIFF_DRIVE, choices=BASES)
    """diff_drive (TurtleBot 4 / Create 3, the simulator's unicycle robot) or holonomic (the simulator's reference robot)."""
    control_hz: float = opt(50.0, ge=5, le=200)
    """Control loop rate: one governor step and (while not quiet) one command per cycle."""
    react_to_actions: bool = True
    """Also run a cycle at once on each new, valid policy action (rate-limited), instead of only at the next tick."""
    action_min_interval_s: float = opt(0.01, ge=0.002, le=1.0)
    """Rate limit of the action-triggered cycles: at most one per this many s (the base then gets at most control_hz + 1/this commands per second)."""
    max_linear: float = opt(tb4.MAX_LINEAR, gt=0, le=1.0)
    """Top speed, m/s (TurtleBot 4 / Create 3 without safety_override: 0.306); the policy's top speed maps to it."""
    max_reverse: float = opt(0.0, ge=0, le=1.0)
    """Top reverse speed of a differential drive, m/s (0: never back up)."""
    max_angular: float = opt(tb4.MAX_ANGULAR, gt=0, le=10)
    """Top yaw rate, rad/s."""
    max_linear_accel: float = opt(tb4.MAX_LINEAR_ACCEL, gt=0)
    """Linear acceleration limit, m/s^2 (Create 3 wheel_accel_limit: 0.9); safety stops are immediate."""
    max_angular_accel: float = opt(3.2, gt=0)
    """Yaw acceleration limit, rad/s^2 (Nav2 velocity smoother default)."""
    angular_scale: float = opt(1.0, gt=0)
    """Factor on the policy's omega (1: rad/s as the policy commands; max_linear / the policy's top speed keeps the path curvature)."""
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

    def max_command_rate_hz(self) -> float:
        """The most commands per second the base can get: the ticks plus the rate-limited action cycles."""
        return self.control_hz + (1.0 / self.action_min_interval_s if self.react_to_actions else 0.0)


def valid_action(msg: PolicyAction) -> bool:
    """Two finite components and a known kinematics: worth a cycle of its own (anything else waits for the tick)."""
    try:
        a = np.asarray(msg.action, dtype=np.float64)
        return msg.kinematics in KINEMATICS and a.shape == (2,) and bool(np.isfinite(a).all())
    except (TypeError, ValueError):
        return False


def next_trigger(now: float, next_tick: float, stop_pending: bool, action_pending: bool, action_ready_at: float
                 ) -> tuple[str | None, float]:
    """The loop's decision: (the trigger of the cycle to run now or None, when to look again if None).

    A due tick comes first (it takes whatever is pending), then a stop
    command, then a pending action once the rate limit allows it.
    """
    if now >= next_tick:
        return TICK, now
    if stop_pending:
        return STOP, now
    if action_pending and now >= action_ready_at:
        return ACTION, now
    return None, min(next_tick, action_ready_at) if action_pending else next_tick


class ActuationService(Service[ActuationConfig]):
    """Safety governor in front of the base: watchdog, limits, stop radius, stop command."""

    kind = "actuation"
    Config = ActuationConfig

    def setup(self) -> None:
        cfg = self.config
        self.governor = SafetyGovernor(cfg.governor_config())
        self._lock = threading.Lock()  # inputs, counters and the governor's counts (callbacks, detail)
        self._cycle_lock = threading.RLock()  # one cycle at a time, in time order
        self._wake = threading.Event()
        self._action: tuple[PolicyAction, float] | None = None
        self._odom: tuple[Odometry, float] | None = None
        self._peds: tuple[Pedestrians, float] | None = None
        self._stop_latched = cfg.start_stopped
        self._stop_pending = False
        self._pending_actions = 0  # new, valid actions no cycle has taken yet
        self._action_ready_at = -math.inf  # monotonic time from which the rate limit allows the next action cycle
        self._action_seq = 0  # actions received
        self._seq_used = 0  # the newest action a cycle has taken
        self._zero_since: float | None = None
        self.published = 0
        self.cycles = {t: 0 for t in TRIGGERS}
        self.published_by = {t: 0 for t in TRIGGERS}
        self.actions = 0
        self.actions_invalid = 0
        self.actions_repeated = 0
        self.actions_coalesced = 0
        self.actions_rate_limited = 0
        self.out_of_range = 0
        self.stop_commands = 0
        self.releases = 0
        self.overruns = 0
        self.reanchors = 0
        self._wall_offset_ns = time.time_ns() - time.monotonic_ns()
        self.cycle_ms: deque[float] = deque(maxlen=2500)
        self.action_wait_ms: deque[float] = deque(maxlen=2500)  # receipt of a new action -> start of the cycle taking it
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
        msg, rx = r.msg, time.monotonic()
        valid = valid_action(msg)
        wake = False
        with self._lock:
            prev = self._action[0] if self._action is not None else None
            self._action = (msg, rx)
            self._action_seq += 1
            self.actions += 1
            if not valid:
                self.actions_invalid += 1
            elif prev is not None and _same_action(prev, msg):
                self.actions_repeated += 1
            elif self.config.react_to_actions:
                wake = self._pending_actions == 0  # else the loop knows already: a flood costs no extra wake-ups
                self._pending_actions += 1
                if rx < self._action_ready_at:
                    self.actions_rate_limited += 1
        if wake:
            self._wake.set()
        if clip_to_policy_box(msg.action, msg.kinematics, (float(msg.action_high[0]), float(msg.action_high[1])))[2]:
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
            self._stop_pending = True
        if r.msg.stop:
            self.stop_commands += 1
        else:
            self.releases += 1
        self.log.info("%s (%s)", "stop latched" if r.msg.stop else "stop released", r.msg.reason or "no reason given")
        self._wake.set()

    # -- loop -------------------------------------------------------------------------
    def run(self) -> None:
        """The one worker: ticks at ``control_hz``, stop and (rate-limited) action cycles in between."""
        period = 1.0 / self.config.control_hz
        next_tick = time.monotonic()
        while not self.stopping.is_set():
            self._wake.clear()  # before looking, so that a wake-up from now on is not lost
            now = time.monotonic()
            with self._lock:
                stop_pending, action_pending = self._stop_pending, self._pending_actions > 0
                ready_at = self._action_ready_at
            trigger, until = next_trigger(now, next_tick, stop_pending, action_pending, ready_at)
            if trigger is None:
                self._wake.wait(max(0.0, until - now))
                continue
            t0 = time.perf_counter()
            self.cycle(trigger)
            self.cycle_ms.append((time.perf_counter() - t0) * 1e3)
            if trigger == TICK:
                next_tick += period
                after = time.monotonic()
                if next_tick < after - period:
                    self.overruns += 1
                    next_tick = after

    def proposal(self, action: PolicyAction | None, odom: Odometry | None) -> Twist2D | None:
        """The base twist the newest policy action asks for (before the governor)."""
        cfg = self.config
        if action is None:
            return None
        yaw = odom.yaw if odom is not None else 0.0  # without odometry the governor stops anyway
        # The policy's top speed (its training world's: 1 m/s in the reference world, the base's own in the
        # TurtleBot 4 world) becomes the base's.
        high = (float(action.action_high[0]), float(action.action_high[1]))
        return action_to_twist(action.action, action.kinematics, yaw, base=cfg.base,
                               speed_scale=cfg.max_linear / high[0], angular_scale=cfg.angular_scale,
                               heading_gain=cfg.heading_gain, max_angular=cfg.max_angular, high=high)

    def cycle(self, trigger: str = TICK) -> tuple[Twist2D, str]:
        """One governor step on the newest inputs, published by the rules above; ``trigger``: what started it."""
        cfg = self.config
        with self._cycle_lock:
            with self._lock:
                action, odom, peds, latched = self._action, self._odom, self._peds, self._stop_latched
                pending, self._pending_actions = self._pending_actions, 0
                seq, new_action = self._action_seq, self._action_seq > self._seq_used
                self._seq_used = seq
                self._stop_pending = False  # any cycle reads the newest latch
            mono_ns = time.monotonic_ns()  # after reading the inputs: the governor's time and the command's stamp
            now, stamp_ns = mono_ns / 1e9, self._stamp(mono_ns)
            if new_action and action is not None:
                self.action_wait_ms.append(max(0.0, now - action[1]) * 1e3)
            try:
                proposed = self.proposal(action[0] if action else None, odom[0] if odom else None)
            except (TypeError, ValueError):  # a malformed action: no proposal, the governor stops
                proposed = Twist2D(math.nan, math.nan, math.nan)
            clearance = math.inf
            if odom is not None and peds is not None:
                clearance = nearest_clearance((odom[0].x, odom[0].y), cfg.robot_radius_m, peds[0].position,
                                              peds[0].radius)
            with self._lock:
                twist, reason = self.governor.step(now, proposed, action[1] if action else None,
                                                   peds[1] if peds else None, clearance, latched,
                                                   last_odom_s=odom[1] if odom else None)
                self.cycles[trigger] += 1
                if trigger == ACTION:
                    self.actions_coalesced += max(0, pending - 1)
                    self._action_ready_at = now + cfg.action_min_interval_s
                else:
                    self.actions_coalesced += pending
            if reason != self.reason:
                self.message = f"output: {reason}"
            self.reason = reason
            if twist != ZERO:
                self._zero_since = None
                self._publish(twist, reason, stamp_ns, trigger)
            else:
                if self._zero_since is None:
                    self._zero_since = now
                if cfg.always_publish or now - self._zero_since <= cfg.stop_pub_timeout_s:
                    self._publish(twist, reason, stamp_ns, trigger)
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

    def _publish(self, twist: Twist2D, reason: str, stamp_ns: int, trigger: str | None = None) -> None:
        self.pub.publish(VelocityCommand(stamp_ns=stamp_ns, linear_x=twist.linear_x, linear_y=twist.linear_y,
                                         angular_z=twist.angular_z, source=f"{self.name}:{reason}"))
        self.published += 1
        if trigger is not None:
            self.published_by[trigger] += 1

    def teardown(self) -> None:
        pub = getattr(self, "pub", None)
        if pub is not None:
            try:
                with self._cycle_lock:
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
            cycles, published_by = dict(self.cycles), dict(self.published_by)
            actions = (self.actions, self.actions_invalid, self.actions_repeated, self.actions_coalesced,
                       self.actions_rate_limited)
        lat = np.asarray(list(self.cycle_ms)[-1000:] or [0.0])
        wait = list(self.action_wait_ms)[-1000:]
        out = {k: float(v) for k, v in counts.items()}
        out.update({"published": float(self.published), "policy_out_of_range": float(self.out_of_range),
                    "stop_latched": float(latched), "stop_commands": float(self.stop_commands),
                    "stop_releases": float(self.releases), "overruns": float(self.overruns),
                    "clock_reanchors": float(self.reanchors),
                    "cycle_ms_p50": float(np.percentile(lat, 50)), "cycle_ms_p99": float(np.percentile(lat, 99))})
        out.update({f"cycles/{t}": float(n) for t, n in cycles.items()})
        out.update({f"published/{t}": float(n) for t, n in published_by.items()})
        out.update({"actions": float(actions[0]), "actions_invalid": float(actions[1]),
                    "actions_repeated": float(actions[2]), "actions_coalesced": float(actions[3]),
                    "actions_rate_limited": float(actions[4]),
                    "max_command_rate_hz": self.config.max_command_rate_hz()})
        if wait:  # no action yet: no figure (a NaN would make the whole status reply unencodable)
            out.update({"action_wait_ms_p50": float(np.percentile(wait, 50)), "action_wait_ms_p99": float(np.percentile(wait, 99))})
        if last_stop is not None:
            out["last_stop_base_time_s"] = last_stop.base_stop_time_s
            out["last_stop_base_distance_m"] = last_stop.base_stop_distance_m
        return out


def _same_action(a: PolicyAction, b: PolicyAction) -> bool:
    """``b`` repeats ``a`` exactly (a duplicate delivery): no reason for a cycle of its own."""
    try:
        return (a.stamp_ns == b.stamp_ns and a.kinematics == b.kinematics
                and bool(np.array_equal(np.asarray(a.action), np.asarray(b.action))))
    except (TypeError, ValueError):
        return False
