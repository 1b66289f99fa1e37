"""``splc trial``: closed-loop episodes on the emulated robot, judged by the emulator's ground truth.

The deploy profile (``turtlebot-emulated``) runs through the launcher as every job
does (:func:`services.jobs.runner.run_job`), with its emulator in episode mode.
Once every service is healthy the trial asks the emulator for N episodes
(``RunRequest`` on ``splc/<robot>/run/request``); the emulator plays them in real
time against the whole robot path, ends each by the crowd world's rules, resets
the base and the crowd, and announces every end (``EpisodeEvent``) and the run's
(``RunFinished``). Meanwhile the trial follows each ``/scan`` to the first
``/cmd_vel`` computed from it exactly as ``splc bench latency`` does
(:mod:`services.bench.latency_bench`: a client of the emulator's ROS-side
router, and a listener on the SPLC bus).
"""
from __future__ import annotations

import dataclasses
import math
import queue
import threading
import time
import uuid
from pathlib import Path
from typing import Any, TextIO

from adapters.bus import Bus, BusConfig
from contracts import EpisodeEvent, RunFinished, RunRequest, keys
from services.bench.latency_bench import TraceLog, listen_ros, listen_splc, percentiles, trace
from services.emulator.service import EmulatorConfig
from services.jobs.runner import JobError, run_job
from services.launcher.profile import Profile, load_profile
from services.policy.policies import parse_spec
from services.runtime import build_config
from splc_domain.crowd.seeds import TEST_SEED_OFFSET

OUTCOMES = ("success", "collision", "timeout")
STARTUP_S = 180.0
"""Allowed for the profile to become healthy and the first episode to start (the first start compiles the crowd kernels)."""
EPISODE_SLACK_S = 10.0
"""Allowed per episode beyond the world's time limit (a slow reset, a loaded machine)."""


@dataclasses.dataclass(frozen=True)
class TrialSpec:
    profile: str = "turtlebot-emulated"
    policy: str = "goal"
    """goal, a checkpoint path or artifact:<sha256> (the policy service's ``policy``)."""
    episodes: int = 10
    seed_start: int = TEST_SEED_OFFSET
    """Episode k's crowd comes from seed seed_start + k."""
    overrides: dict[str, dict[str, Any]] = dataclasses.field(default_factory=dict)
    """``--set`` overrides, by service name."""

    def __post_init__(self) -> None:
        if self.episodes < 1 or self.seed_start < 0:
            raise JobError(f"a trial needs --episodes >= 1 and --seed-start >= 0, got {self.episodes} and {self.seed_start}")


@dataclasses.dataclass(frozen=True)
class _Plan:
    """What the trial needs to know of the profile, with the overrides applied."""

    overrides: dict[str, dict[str, Any]]
    robot: str
    emulator: EmulatorConfig


def _plan(spec: TrialSpec, profile: Profile) -> _Plan:
    modules = {s.module: s for s in profile.services}
    if "emulator" not in modules or "policy" not in modules:
        raise JobError(f"profile {profile.name}: a trial needs an emulator and a policy service "
                       f"(it has {', '.join(s.module for s in profile.services)})")
    unknown = sorted(set(spec.overrides) - {s.name for s in profile.services})
    if unknown:
        raise JobError(f"--set {unknown[0]}.KEY: profile {profile.name} has no service {unknown[0]!r}")
    emu, pol = modules["emulator"].name, modules["policy"].name
    overrides = {k: dict(v) for k, v in spec.overrides.items()}
    overrides.setdefault(pol, {})["policy"] = spec.policy
    overrides.setdefault(emu, {})["episode_mode"] = True
    if parse_spec(spec.policy)[0] == "path" and "profile" not in overrides[emu]:
        # A checkpoint meets the crowd of the world it was trained for (a TurtleBot 4 policy: turtlebot4).
        overrides[emu]["profile"] = _checkpoint_world(spec.policy)
    if "actuation" in modules:  # as splc bench latency: a robot held at zero still commands, so every scan is traced
        overrides.setdefault(modules["actuation"].name, {}).setdefault("always_publish", True)
    cfg = build_config(EmulatorConfig, {**modules["emulator"].config, **overrides[emu]})
    cfg.validate()  # a bad --set fails here, in one line, before anything starts
    return _Plan(overrides, cfg.robot, cfg)


def _checkpoint_world(policy: str) -> str:
    from adapters.learning.offline_rl.checkpoint import checkpoint_world  # torch only for a checkpoint

    try:
        return checkpoint_world(policy)
    except (OSError, ValueError, RuntimeError, KeyError) as exc:
        raise JobError(f"--policy {policy}: not a policy checkpoint ({exc})") from None


class _Watch:
    """The trial's side of the run: the request, the episode events, the latency log (fed from bus threads)."""

    def __init__(self, spec: TrialSpec, plan: _Plan) -> None:
        self.spec, self.plan = spec, plan
        self.run_id = f"trial-{uuid.uuid4().hex[:8]}"
        self.ends: queue.SimpleQueue[EpisodeEvent] = queue.SimpleQueue()
        self.started = threading.Event()
        self.window = [0, 0]  # time.time_ns() of the first start and the last end
        self.log = TraceLog()
        self.ros: Bus | None = None
        self._request: Any = None  # the RunRequest publisher, made in the first tick

    def _on_event(self, ev: EpisodeEvent) -> None:
        now = time.time_ns()
        if not self.started.is_set():  # only the run this trial asked for plays: any event is one of its episodes
            self.window[0] = now
            self.started.set()
        if ev.event == "end":
            self.window[1] = now
            self.ends.put(ev)

    def tick(self, bus: Bus) -> None:
        """Called by the job runner every 0.5 s once the profile is healthy: set up, then ask until the run starts."""
        if self._request is None:
            cfg = self.plan.emulator
            bus.subscribe(EpisodeEvent, keys.stream(self.plan.robot, EpisodeEvent.STREAM), lambda r: self._on_event(r.msg))
            if cfg.ros_listen:  # a client of the emulated robot's router, as the robot's own ROS nodes are
                self.ros = Bus.open(BusConfig(mode="client", connect=(cfg.ros_listen[0],), multicast=False, require_peers_s=10.0))
            listen_ros(self.log, self.ros or bus, cfg.ros_mapping_config(), cfg.cmd_vel_type)
            listen_splc(self.log, bus, self.plan.robot)
            self.log.recording = True
            self._request = bus.publisher(RunRequest, keys.stream(self.plan.robot, RunRequest.STREAM))
        if not self.started.is_set():  # the emulator ignores a repeat of the run it has taken
            self._request.publish(RunRequest(stamp_ns=time.time_ns(), run_id=self.run_id, seed_plan="custom",
                                             seed_start=self.spec.seed_start, episodes=self.spec.episodes, worlds=1))

    def close(self) -> None:
        self.log.recording = False
        if self.ros is not None:
            self.ros.close()


def run_trial(spec: TrialSpec, out: Path, *, bus_config: BusConfig, log: TextIO | None = None) -> dict[str, Any]:
    """Run the trial; returns the report (see :func:`report`)."""
    t0 = time.monotonic()
    profile = load_profile(spec.profile, bus_config)
    plan = _plan(spec, profile)
    watch = _Watch(spec, plan)
    world = plan.emulator.settings().world
    timeout_s = STARTUP_S + spec.episodes * (world.time_limit + EPISODE_SLACK_S)
    try:
        finished = run_job(spec.profile, plan.overrides, out, RunFinished, keys.stream(plan.robot, RunFinished.STREAM),
                           lambda _m, _b: {}, tick=watch.tick, log=log, timeout_s=timeout_s,
                           accept=lambda m: m.run_id == watch.run_id, bus_config=bus_config)
    finally:
        watch.close()
    ends: list[EpisodeEvent] = []
    while not watch.ends.empty():
        ends.append(watch.ends.get())
    if finished.episodes != spec.episodes or len(ends) != spec.episodes:
        raise JobError(f"the emulator ended {finished.episodes} episodes, the trial saw {len(ends)}, of {spec.episodes}")
    with watch.log.lock:
        stages, counts = trace(watch.log, plan.emulator.ros_distro, plan.emulator.cmd_vel_type, tuple(watch.window))  # type: ignore[arg-type]
    latency = percentiles(stages["scan_to_cmd"])
    return report(spec, plan.emulator.ros_mapping, ends, latency, counts, time.monotonic() - t0)


def _mean(xs: list[float]) -> float | None:
    return sum(xs) / len(xs) if xs else None


def report(spec: TrialSpec, mapping: str, ends: list[EpisodeEvent], latency: dict[str, float], counts: dict[str, int],
           wall_s: float) -> dict[str, Any]:
    """The trial's figures (JSON-ready: a figure with no episode to average is null)."""
    n = len(ends)
    rate = {o: sum(e.outcome == o for e in ends) / n for o in OUTCOMES}
    m = [e.metrics for e in ends]
    finite = [x for x in latency.values() if math.isfinite(x)]
    return {
        "profile": spec.profile, "policy": spec.policy, "ros_mapping": mapping, "episodes": n, "seed_start": spec.seed_start,
        "success_rate": rate["success"], "collision_rate": rate["collision"], "timeout_rate": rate["timeout"],
        "mean_time_to_goal_s": _mean([e.time_s for e in ends if e.outcome == "success"]),
        "min_separation_m": _mean([x["min_separation_m"] for x in m]),
        "path_length_m": _mean([x["path_length_m"] for x in m]),
        "scan_to_cmd_ms_p50": latency["p50"] if finite else None, "scan_to_cmd_ms_p99": latency["p99"] if finite else None,
        "scans": counts["scans"], "scans_traced": counts["traced"],
        "commands": int(sum(x["commands"] for x in m)),
        "commands_over_limits": int(sum(x["commands_over_limits"] for x in m)),
        "commands_stepped_to_zero": int(sum(x["commands_stepped_to_zero"] for x in m)),
        "episode_results": [{"episode": e.episode, "seed": e.seed, "outcome": e.outcome, "time_s": e.time_s,
                             "min_separation_m": e.metrics["min_separation_m"], "path_length_m": e.metrics["path_length_m"],
                             "goal_distance_m": e.metrics["goal_distance_m"],
                             "commands_over_limits": int(e.metrics["commands_over_limits"])} for e in ends],
        "wall_s": wall_s,
    }
