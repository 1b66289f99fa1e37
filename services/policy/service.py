"""Runs a navigation policy on live odometry, goal and pedestrians at ``rate_hz``; publishes PolicyAction.

Inputs: ``splc/<robot>/odom``, ``splc/<robot>/goal`` and the pedestrians,
``splc/<robot>/peds/truth`` (simulator ground truth) or ``peds/tracked`` (the
leg tracker), chosen by ``perception``. Each tick builds the simulator's
observation (:func:`splc_domain.control.observation_for_policy`) and publishes
the policy's action on ``splc/<robot>/policy/action``, unchanged except for the
frame (below). Limits, scaling and every safety rule are the actuation
service's job; this one only refuses to act on inputs it does not trust:

* no odometry, goal or pedestrians yet, or odometry / pedestrians received
  more than ``max_input_age_s`` ago: nothing is published (the actuation
  watchdog then stops the robot), counted as ``skipped/...``;
* a non-finite action is not published (``skipped/non_finite``);
* within the goal's tolerance the action is zero (``at_goal``): on a real
  robot nobody resets the episode.

**Rate.** The default 10 Hz is faster than the 4 Hz (dt 0.25 s) the policy
was trained at, on purpose. The policy is a memoryless feedback law: its
input is the current state only (no history, no frame stacking), so asking
it more often returns the same action for the same state and only shortens
the zero-order hold between a change in the world and the response (0.1 s
instead of 0.25 s). And the actuation watchdog must see outputs more often
than its timeout (0.2 s), which 4 Hz could not give.

**Trigger.** With ``tick_on_perception`` a tick also runs as soon as a new
pedestrian message arrives (the leg tracker publishes one per scan), and the
timer restarts from it, so a scan's tracks reach the actuation service
without waiting up to a whole period, and outputs are still never more than
``1 / rate_hz`` apart (the watchdog's floor).

**Frame.** A holonomic policy's action is a world-frame velocity and a
unicycle's ``theta`` feature depends on the absolute heading, both learnt in
worlds where the goal lies straight up (+y) from the start. With
``holonomic_frame = "odom"`` the odom frame is taken to be that world frame
(true for the simulator). With ``"goal_anchored"`` every new goal (a new
``NavGoal.episode`` or position) fixes the rotation that turns the bearing
from the robot to the goal into +y (``training_frame_rotation``); states are
rotated into that frame for the policy and holonomic actions rotated back
into odom, so a robot whose odom x axis points at its goal (TurtleBot) sees
the situation the policy was trained on.
"""
from __future__ import annotations

import dataclasses
import math
import threading
import time
from pathlib import Path

import numpy as np

from adapters.bus import Received
from contracts import NavGoal, Odometry, Pedestrians, PolicyAction, keys
from services.runtime import ConfigError, Service, ServiceConfig, opt
from services.policy.policies import live_input, load_checkpoint_policy, observation_world, parse_spec
from splc_domain.control import HOLONOMIC, KINEMATICS, GoalPolicy, Policy, rotate_xy, training_frame_rotation
from splc_domain.control.observation import PAD_DISTANCE_M

PERCEPTION_STREAMS = {"truth": "peds/truth", "tracker": "peds/tracked"}


@dataclasses.dataclass(frozen=True)
class PolicyConfig(ServiceConfig):
    policy: str = "goal"
    """goal (built-in heuristic, straight to the goal), a checkpoint path, or artifact:<sha256> fetched over the bus."""
    perception: str = opt("truth", choices=tuple(PERCEPTION_STREAMS))
    """Pedestrians from the simulator's ground truth (peds/truth) or the leg tracker (peds/tracked)."""
    rate_hz: float = opt(10.0, ge=1, le=100)
    """Policy rate; faster than the 4 Hz training step is fine (a memoryless feedback law) and the watchdog needs it."""
    tick_on_perception: bool = False
    """Also tick at once on each new pedestrian message (the timer restarts from it): lowest scan-to-action latency."""
    kinematics: str = opt("holonomic", choices=KINEMATICS)
    """Kinematics of the goal heuristic's action (a checkpoint's own kinematics always wins)."""
    goal_speed: float = opt(1.0, gt=0, le=1.0)
    """Speed of the goal heuristic in policy units, m/s (1 = the training v_pref)."""
    holonomic_frame: str = opt("odom", choices=("odom", "goal_anchored"))
    """odom: odom is the training world's frame (simulator); goal_anchored: rotate so each new goal lies along +y as in training."""
    max_input_age_s: float = opt(0.5, gt=0)
    """Publish nothing when odometry or pedestrians were received longer ago than this, s."""
    pad_distance_m: float = opt(PAD_DISTANCE_M, gt=0)
    """Missing pedestrians become stationary dummies this far behind the robot, m."""
    device: str = "cpu"
    """Torch device of a checkpoint policy."""
    torch_threads: int = opt(1, ge=0)
    """Torch CPU threads of a checkpoint policy (0: torch's default); one keeps inference from starving the control loop."""
    artifact_cache: str = "runs/cache/artifacts"
    """Local cache directory of artifacts fetched over the bus."""
    artifact_timeout_s: float = opt(30.0, gt=0)
    """How long to wait for an artifact server per chunk, s."""

    def validate(self) -> None:
        super().validate()
        try:
            kind, value = parse_spec(self.policy)
        except ValueError as exc:
            raise ConfigError(f"policy: {exc}") from None
        if kind == "path" and not Path(value).is_file():
            raise ConfigError(f"policy: checkpoint {value!r} does not exist (or use goal / artifact:<sha256>)")


class PolicyService(Service[PolicyConfig]):
    """A navigation policy on live states; its raw actions go to the actuation service."""

    kind = "policy"
    Config = PolicyConfig

    def setup(self) -> None:
        cfg = self.config
        self.policy: Policy = self._load_policy()
        # The observation's constants (radii, preferred speed) are the training world's, whatever the real robot's.
        self.world = observation_world(self.policy)
        self.action_high = np.asarray(self.policy.action_high, dtype=np.float64)
        self._lock = threading.Lock()
        self._odom: tuple[Odometry, float] | None = None
        self._goal: NavGoal | None = None
        self._peds: tuple[Pedestrians, float] | None = None
        self._goal_key: tuple[int, float, float] | None = None
        self.rotation = 0.0
        self.published = 0
        self.at_goal = 0
        self.skipped: dict[str, int] = {"no_input": 0, "stale_input": 0, "non_finite": 0, "error": 0}
        self.infer_ms: list[float] = []
        self.perception_ticks = 0
        self._wake = threading.Event()
        self.pub = self.bus.publisher(PolicyAction, keys.stream(cfg.robot, PolicyAction.STREAM))
        self.bus.subscribe(Odometry, keys.stream(cfg.robot, Odometry.STREAM), self._on_odom)
        self.bus.subscribe(NavGoal, keys.stream(cfg.robot, NavGoal.STREAM), self._on_goal)
        self.bus.subscribe(Pedestrians, keys.stream(cfg.robot, PERCEPTION_STREAMS[cfg.perception]), self._on_peds)
        self.message = (f"policy {self.policy.name} ({self.policy.kinematics}) on {cfg.perception} at {cfg.rate_hz:g} Hz"
                        + (" and on each pedestrian message" if cfg.tick_on_perception else ""))
        self.log.info("%s", self.message)

    def _load_policy(self) -> Policy:
        cfg = self.config
        kind, value = parse_spec(cfg.policy)
        if kind == "goal":
            return GoalPolicy(cfg.kinematics, cfg.goal_speed)
        if kind == "artifact":
            from adapters.artifacts import ArtifactCache, fetch

            path = fetch(self.bus, value, ArtifactCache(Path(cfg.artifact_cache)), timeout_s=cfg.artifact_timeout_s)
            return load_checkpoint_policy(path, f"artifact:{value[:12]}", cfg.device, cfg.torch_threads)
        return load_checkpoint_policy(Path(value), Path(value).name, cfg.device, cfg.torch_threads)

    # -- inputs -----------------------------------------------------------------------
    def _on_odom(self, r: Received[Odometry]) -> None:
        with self._lock:
            self._odom = (r.msg, time.monotonic())

    def _on_goal(self, r: Received[NavGoal]) -> None:
        with self._lock:
            self._goal = r.msg

    def _on_peds(self, r: Received[Pedestrians]) -> None:
        with self._lock:
            self._peds = (r.msg, time.monotonic())
        if self.config.tick_on_perception:
            self._wake.set()

    # -- loop -------------------------------------------------------------------------
    def run(self) -> None:
        period = 1.0 / self.config.rate_hz
        on_perception = self.config.tick_on_perception
        next_t = time.monotonic()
        while not self.stopping.is_set():
            now = time.monotonic()
            woken = on_perception and self._wake.is_set()
            if woken or now >= next_t:
                if woken:
                    self._wake.clear()  # before the tick: a message arriving during it wakes the next one
                    self.perception_ticks += 1
                try:
                    self.tick()
                except Exception as exc:  # a policy bug must not kill the service; the actuation watchdog stops the robot
                    self.skipped["error"] += 1
                    self.bus.ratelog.warning("tick", "policy tick failed: %r", exc)
                if woken:
                    next_t = now + period  # the timer restarts from a perception tick
                else:
                    next_t += period
                    if next_t < now:
                        next_t = now
            wait = max(0.0, next_t - time.monotonic())
            if on_perception:
                self._wake.wait(min(wait, 0.1))  # at least every 0.1 s to see ``stopping``
            else:
                self.stopping.wait(wait)

    def tick(self) -> PolicyAction | None:
        """One policy step; returns what was published (None: nothing)."""
        cfg = self.config
        with self._lock:
            odom, goal, peds = self._odom, self._goal, self._peds
        if odom is None or goal is None or peds is None:
            self.skipped["no_input"] += 1
            return None
        now = time.monotonic()
        if now - odom[1] > cfg.max_input_age_s or now - peds[1] > cfg.max_input_age_s:
            self.skipped["stale_input"] += 1
            return None
        o, p = odom[0], peds[0]
        robot_xy = np.array([o.x, o.y])
        goal_xy = np.array([goal.x, goal.y])
        key = (goal.episode, goal.x, goal.y)
        if key != self._goal_key:
            self._goal_key = key
            self.rotation = training_frame_rotation(robot_xy, goal_xy) if cfg.holonomic_frame == "goal_anchored" else 0.0
        if math.hypot(goal.x - o.x, goal.y - o.y) < goal.tolerance:
            action = np.zeros(2)
            self.at_goal += 1
        else:
            c, s = math.cos(o.yaw), math.sin(o.yaw)
            vel_world = np.array([c * o.vx - s * o.vy, s * o.vx + c * o.vy])
            rot = self.rotation
            t0 = time.perf_counter()
            x = live_input(self.policy, rotate_xy(robot_xy, rot), rotate_xy(vel_world, rot), o.yaw + rot, rotate_xy(goal_xy, rot),
                           rotate_xy(p.position.reshape(-1, 2), rot), rotate_xy(p.velocity.reshape(-1, 2), rot),
                           robot_radius=self.world.robot_radius, ped_radius=self.world.ped_radius,
                           v_pref=self.world.robot_v_pref,
                           pad_distance=cfg.pad_distance_m)
            action = np.asarray(self.policy.act(x), dtype=np.float64).reshape(2)
            self.infer_ms.append((time.perf_counter() - t0) * 1e3)
            if len(self.infer_ms) > 2000:
                del self.infer_ms[:1000]
            if not np.isfinite(action).all():
                self.skipped["non_finite"] += 1
                self.bus.ratelog.warning("nonfinite", "policy %s returned %s: not published", self.policy.name, action)
                return None
            if self.policy.kinematics == HOLONOMIC and rot != 0.0:
                action = rotate_xy(action, -rot)
        msg = PolicyAction(stamp_ns=time.time_ns(), kinematics=self.policy.kinematics, action=action,
                           action_high=self.action_high, perception_stamp_ns=p.stamp_ns, policy=self.policy.name)
        self.pub.publish(msg)
        self.published += 1
        return msg

    def detail(self) -> dict[str, float]:
        lat = np.asarray(getattr(self, "infer_ms", []) or [0.0])
        out = {"published": float(getattr(self, "published", 0)), "at_goal": float(getattr(self, "at_goal", 0)),
               "frame_rotation_rad": float(getattr(self, "rotation", 0.0)),
               "perception_ticks": float(getattr(self, "perception_ticks", 0)),
               "infer_ms_p50": float(np.percentile(lat, 50)), "infer_ms_p99": float(np.percentile(lat, 99)),
               "checkpoint": float(getattr(getattr(self, "policy", None), "obs_dim", 0) > 0)}  # only checkpoints read observations
        out.update({f"skipped/{k}": float(v) for k, v in getattr(self, "skipped", {}).items()})
        return out
