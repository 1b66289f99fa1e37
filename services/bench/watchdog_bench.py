"""Watchdog and invalid-command bench of the actuation service (shared reliability notes, tests 4, 5, 6).

Setup, all separate processes on this machine's loopback bus: the realtime
simulator (unicycle robot, as the TurtleBot 4), the leg tracker, the
actuation service and the policy service (goal heuristic), both on tracked
pedestrians. One simulator, tracker and actuation process serve the whole
run; what a trial kills is restarted for the next.

* **Policy trials** (test 4): wait until the robot is driving (the last 10
  commands non-zero with reason ``ok``), wait a random 0-100 ms (so kills
  land at every phase of the 10 Hz policy cycle), ``kill -9`` the policy
  process, find the first zero command on ``cmd_vel``.
* **Perception trials** (test 6): the same with the *leg tracker* killed.
* **Injection** (test 5): a stream of hostile ``PolicyAction``s at 50 Hz for
  ``inject_s`` seconds with the policy alive and again with it dead: NaN and
  Inf actions (hand-built payloads; the contract cannot carry them, so the
  bus rejects them on decode), huge finite values, sign flips every message
  (acceleration stress), both kinematics.

Figures. Times are this process's receipt times (one monotonic clock) of the
messages on the bus:

* ``*_from_last_output_ms``: first zero command minus the last policy action
  (perception trials: the last tracker message) received before it. This is
  the figure the 300 ms pass mark applies to (it is >= the time from the kill);
* ``*_from_kill_ms``: first zero minus the kill;
* ``*_last_nonzero_to_zero_ms``: first zero minus the last non-zero command
  (the command period: it shows the zero is not ramped);
* ``violations``: trials over 300 ms; ``preempted``: trials whose first zero
  came from another rule (e.g. a tracked pedestrian inside the stop radius);
  they still count as stopped, and the bench runs further trials until
  ``trials`` trials were decided by the watchdog.

Every command seen on ``cmd_vel`` during the whole run is audited
(:func:`audit_commands`): non-finite, over ``max_linear`` / ``max_angular``,
lateral or reverse speed on a differential drive, and changes beyond the
acceleration limits between consecutive commands (by their stamps; a safety
stop's step to exactly zero is exempt by design and reported as
``safety_stop_max_step_mps``: the Create 3 absorbs it at its own 0.9 m/s^2,
taking ``base_stop_time_s``).
"""
from __future__ import annotations

import math
import os
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import msgpack
import numpy as np

from adapters.bus import Bus, BusConfig, free_hub_port
from contracts import Pedestrians, PolicyAction, Qos, ServiceStatus, VelocityCommand, keys
from services.runtime.memory import service_environment
from splc_domain.control.twist import standard_action_high

ROBOT = "sim0"
LIMIT_MS = 300.0
REPO = Path(__file__).resolve().parents[2]


# ---------------------------------------------------------------------------------------
# Pieces the e2e tests reuse


@dataclass(frozen=True)
class Limits:
    max_linear: float = 0.306
    max_angular: float = 1.9
    max_linear_accel: float = 0.9
    max_angular_accel: float = 3.2
    max_reverse: float = 0.0
    diff_drive: bool = True


def reason_of(cmd: VelocityCommand) -> str:
    """The governor's reason the actuation service writes into ``source`` (``<name>:<reason>``)."""
    return cmd.source.rsplit(":", 1)[-1]


def is_zero(cmd: VelocityCommand) -> bool:
    return cmd.linear_x == 0.0 and cmd.linear_y == 0.0 and cmd.angular_z == 0.0


def audit_commands(cmds: Iterable[VelocityCommand], limits: Limits = Limits(), tol: float = 1e-4) -> dict[str, float]:
    """Counts of commands that break a rule; ``tol`` (m/s, rad/s) absorbs clock-read jitter in the stamps."""
    out = {"commands": 0, "non_finite": 0, "over_speed": 0, "over_angular": 0, "lateral": 0, "reverse": 0,
           "over_accel": 0, "over_angular_accel": 0, "safety_stop_steps": 0}
    max_v = max_w = max_acc = max_wacc = stop_step = 0.0
    prev: VelocityCommand | None = None
    for c in cmds:
        out["commands"] += 1
        vals = (c.linear_x, c.linear_y, c.angular_z)
        if not all(math.isfinite(v) for v in vals):
            out["non_finite"] += 1
            prev = None
            continue
        speed = math.hypot(c.linear_x, c.linear_y)
        max_v, max_w = max(max_v, speed), max(max_w, abs(c.angular_z))
        if speed > limits.max_linear + 1e-9:
            out["over_speed"] += 1
        if abs(c.angular_z) > limits.max_angular + 1e-9:
            out["over_angular"] += 1
        if limits.diff_drive and c.linear_y != 0.0:
            out["lateral"] += 1
        if limits.diff_drive and c.linear_x < -limits.max_reverse - 1e-9:
            out["reverse"] += 1
        if prev is not None:
            dt = (c.stamp_ns - prev.stamp_ns) / 1e9
            dv = math.hypot(c.linear_x - prev.linear_x, c.linear_y - prev.linear_y)
            dw = abs(c.angular_z - prev.angular_z)
            if is_zero(c) and reason_of(c) != "ok":
                out["safety_stop_steps"] += int(dv > 0 or dw > 0)
                stop_step = max(stop_step, dv)
            elif dt > 0:
                max_acc, max_wacc = max(max_acc, dv / dt), max(max_wacc, dw / dt)
                out["over_accel"] += int(dv > limits.max_linear_accel * dt + tol)
                out["over_angular_accel"] += int(dw > limits.max_angular_accel * dt + tol)
            else:
                out["over_accel"] += int(dv > tol)
                out["over_angular_accel"] += int(dw > tol)
        prev = c
    return {**{k: float(v) for k, v in out.items()}, "max_speed_mps": max_v, "max_angular_radps": max_w,
            "max_accel_mps2": max_acc, "max_angular_accel_radps2": max_wacc, "safety_stop_max_step_mps": stop_step}


class Monitor:
    """Records ``cmd_vel``, policy actions and pedestrians with their receipt times (lossless, in order)."""

    def __init__(self, bus: Bus, robot: str = ROBOT, perception_stream: str = "peds/tracked") -> None:
        self._lock = threading.Lock()
        self.cmds: list[tuple[float, VelocityCommand]] = []
        self.actions: list[float] = []
        self.peds: list[float] = []
        bus.subscribe(VelocityCommand, keys.stream(robot, VelocityCommand.STREAM), self._on_cmd, qos=Qos.LOSSLESS)
        bus.subscribe(PolicyAction, keys.stream(robot, PolicyAction.STREAM), self._on_action, qos=Qos.LOSSLESS)
        bus.subscribe(Pedestrians, keys.stream(robot, perception_stream), self._on_peds, qos=Qos.LOSSLESS)

    def _on_cmd(self, r: Any) -> None:
        t = time.monotonic()
        with self._lock:
            self.cmds.append((t, r.msg))

    def _on_action(self, r: Any) -> None:
        t = time.monotonic()
        with self._lock:
            self.actions.append(t)

    def _on_peds(self, r: Any) -> None:
        t = time.monotonic()
        with self._lock:
            self.peds.append(t)

    def moving(self, count: int = 10, min_speed: float = 0.05, max_age_s: float = 0.1) -> bool:
        """The last ``count`` commands drive (``ok``, at least ``min_speed``) and the newest is recent."""
        with self._lock:
            last = self.cmds[-count:]
        return (len(last) == count and time.monotonic() - last[-1][0] < max_age_s
                and all(reason_of(c) == "ok" and c.linear_x >= min_speed for _, c in last))

    def first_zero_after(self, t: float) -> tuple[float, VelocityCommand] | None:
        with self._lock:
            cmds = list(self.cmds)
        for rx, c in cmds:
            if rx > t and is_zero(c):
                return rx, c
        return None

    def last_before(self, which: str, t: float) -> float | None:
        with self._lock:
            times = list(self.actions if which == "actions" else self.peds)
        before = [x for x in times if x < t]
        return before[-1] if before else None

    def last_nonzero_before(self, t: float) -> float | None:
        with self._lock:
            cmds = list(self.cmds)
        before = [rx for rx, c in cmds if rx < t and not is_zero(c)]
        return before[-1] if before else None

    def commands(self) -> list[VelocityCommand]:
        with self._lock:
            return [c for _, c in self.cmds]


def wait_until(predicate: Any, timeout_s: float, what: str, poll_s: float = 0.005) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(poll_s)


def nan_policy_payload(value: float, kinematics: str = "holonomic") -> bytes:
    """A PolicyAction whose action holds ``value`` (NaN, Inf): the contract forbids it, so built by hand."""
    msg = PolicyAction(stamp_ns=time.time_ns(), kinematics=kinematics, action=np.zeros(2),
                       action_high=np.array(standard_action_high(kinematics)), perception_stamp_ns=0, policy="inject")
    wire = msg.to_wire()
    wire["action"]["data"] = np.array([value, -value], dtype="<f8").tobytes()
    return msgpack.packb(wire, use_bin_type=True)


# ---------------------------------------------------------------------------------------
# The bench



class ServiceProcess:
    """A service process whose output is drained (a full pipe would block it) and kept for diagnosis."""

    def __init__(self, module: str, hub: str, *args: str) -> None:
        self.module = module
        # The bus as flags (the service's entry point reads them); -u: its lines reach the drain as written.
        self.p = subprocess.Popen([sys.executable, "-u", "-m", f"services.{module}", "--hub", hub, *args], cwd=REPO,
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                  env=service_environment(module, os.environ))  # as the launcher starts it
        self.lines: list[str] = []
        threading.Thread(target=self._drain, daemon=True).start()

    def _drain(self) -> None:
        assert self.p.stdout is not None
        for line in self.p.stdout:
            self.lines.append(line.decode(errors="replace").rstrip())
            del self.lines[:-200]

    def kill(self) -> None:
        self.p.kill()
        self.p.wait(timeout=10)

    def stop(self) -> None:
        if self.p.poll() is None:
            self.p.terminate()
            try:
                self.p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.p.kill()


@dataclass
class _Trials:
    from_last_output_ms: list[float] = field(default_factory=list)
    from_kill_ms: list[float] = field(default_factory=list)
    last_nonzero_to_zero_ms: list[float] = field(default_factory=list)
    preempted: dict[str, int] = field(default_factory=dict)
    restart_s: list[float] = field(default_factory=list)

    def figures(self, prefix: str) -> dict[str, float]:
        out: dict[str, float] = {f"{prefix}_trials": float(len(self.from_last_output_ms))}
        for name, xs in (("from_last_output_ms", self.from_last_output_ms), ("from_kill_ms", self.from_kill_ms),
                         ("last_nonzero_to_zero_ms", self.last_nonzero_to_zero_ms)):
            a = np.asarray(xs or [math.nan])
            out[f"{prefix}_{name}_max"] = float(a.max())
            out[f"{prefix}_{name}_p99"] = float(np.percentile(a, 99))
            out[f"{prefix}_{name}_mean"] = float(a.mean())
        out[f"{prefix}_violations"] = float(sum(x > LIMIT_MS for x in self.from_last_output_ms))
        out[f"{prefix}_preempted"] = float(sum(self.preempted.values()))
        out[f"{prefix}_restart_s_mean"] = float(np.mean(self.restart_s)) if self.restart_s else math.nan
        return out


class WatchdogBench:
    def __init__(self, seed: int = 0, log: bool = False) -> None:
        self.cfg = BusConfig(hub=f"tcp/127.0.0.1:{free_hub_port()}")
        self.bus = Bus.open(self.cfg)
        self.mon = Monitor(self.bus)
        self.rng = np.random.default_rng(seed)
        self.log = log
        self.procs: dict[str, ServiceProcess] = {}

    def say(self, text: str) -> None:
        if self.log:
            print(f"[watchdog-bench] {text}", file=sys.stderr, flush=True)

    def start(self, what: str) -> None:
        args = {"sim": ("--stepping", "realtime", "--kinematics", "unicycle", "--seed-plan", "test"),
                "leg_tracker": (), "actuation": ("--perception", "tracker"),
                "policy": ("--perception", "tracker")}[what]
        self.procs[what] = ServiceProcess(what, self.cfg.hub, *args)

    def healthy(self, name: str, timeout_s: float) -> None:
        wait_until(lambda: keys.health(name) in self.bus.tokens(keys.HEALTH_ALL, 0.5), timeout_s, f"{name} health", 0.05)

    def drive(self, timeout_s: float = 60.0) -> None:
        wait_until(self.mon.moving, timeout_s, "the robot to drive")

    def trial(self, victim: str, trials: _Trials, which: str, expected: str) -> None:
        restarted = time.monotonic()
        self.drive()
        trials.restart_s.append(time.monotonic() - restarted)
        time.sleep(float(self.rng.uniform(0.0, 0.1)))
        while not self.mon.moving(count=3):  # a stop (e.g. stop radius) just now: wait for motion again
            self.drive()
        t_kill = time.monotonic()
        self.procs[victim].kill()
        wait_until(lambda: self.mon.first_zero_after(t_kill) is not None, 5.0, "a zero command")
        got = self.mon.first_zero_after(t_kill)
        assert got is not None
        t_zero, cmd = got
        last = self.mon.last_before(which, t_zero)
        nonzero = self.mon.last_nonzero_before(t_zero)
        reason = reason_of(cmd)
        if reason != expected:
            trials.preempted[reason] = trials.preempted.get(reason, 0) + 1
        else:
            trials.from_last_output_ms.append((t_zero - (last if last is not None else t_kill)) * 1e3)
            trials.from_kill_ms.append((t_zero - t_kill) * 1e3)
            trials.last_nonzero_to_zero_ms.append((t_zero - (nonzero if nonzero is not None else t_kill)) * 1e3)
        self.start(victim)

    def inject(self, seconds: float) -> dict[str, float]:
        key = keys.stream(ROBOT, PolicyAction.STREAM)
        pub = self.bus.publisher(PolicyAction, key)
        raw = self.bus.raw_publisher(key, Qos.LATEST)
        counts = {"injected_nan_inf": 0, "injected_over_limit": 0, "injected_in_range": 0}
        hostile = [(1e9, -1e9), (50.0, 50.0), (-3.0, 7.0), (1e300, 1e-300), (5e-324, -5e-324), (-1e6, 1e6)]
        deadline, i = time.monotonic() + seconds, 0
        while time.monotonic() < deadline:
            i += 1
            kin = "unicycle" if (i // 7) % 2 else "holonomic"
            r = self.rng.random()
            if r < 0.3:
                raw.put_bytes(nan_policy_payload(float(self.rng.choice([math.nan, math.inf, -math.inf])), kin))
                counts["injected_nan_inf"] += 1
            else:
                if r < 0.65:
                    a = hostile[int(self.rng.integers(len(hostile)))]
                    counts["injected_over_limit"] += 1
                else:  # in range but flipping sign every message: the acceleration limits must hold
                    a = (1.0, 1.0) if i % 2 else (-1.0, -1.0)
                    counts["injected_in_range"] += 1
                pub.publish(PolicyAction(stamp_ns=time.time_ns(), kinematics=kin, action=np.array(a, dtype=np.float64),
                                         action_high=np.array(standard_action_high(kin)), perception_stamp_ns=0,
                                         policy="inject"))
            time.sleep(0.02)
        return {k: float(v) for k, v in counts.items()}

    def actuation_status(self) -> dict[str, float]:
        replies = self.bus.query(keys.service_query("actuation", "status"), timeout_s=3.0)
        if not replies:
            return {}
        st = ServiceStatus.decode(replies[0][1])
        return {"actuation_dropped_on_decode": float(st.dropped), **{f"actuation/{k}": v for k, v in st.detail.items()}}

    def close(self) -> None:
        for p in reversed(list(self.procs.values())):
            p.stop()
        self.bus.close()


def run(trials: int = 100, quick: bool = False, seed: int = 0, inject_s: float | None = None, log: bool = False
        ) -> dict[str, float]:
    """Kill the policy ``trials`` times, the tracker ``trials`` times, inject hostile actions; figures as above."""
    n = min(trials, 5) if quick else trials
    inject = inject_s if inject_s is not None else (2.0 if quick else 5.0)
    bench = WatchdogBench(seed, log)
    t0 = time.monotonic()
    try:
        for what in ("sim", "leg_tracker", "actuation", "policy"):
            bench.start(what)
        bench.healthy("sim", 180)
        for what in ("leg_tracker", "actuation", "policy"):
            bench.healthy(what, 60)
        policy, tracker = _Trials(), _Trials()
        for label, victim, which, expected, tally in (("policy", "policy", "actions", "policy_timeout", policy),
                                                      ("perception", "leg_tracker", "peds", "perception_timeout", tracker)):
            attempts = 0
            while len(tally.from_last_output_ms) < n and attempts < 3 * n:
                attempts += 1
                bench.trial(victim, tally, which, expected)
                if len(tally.from_last_output_ms) % 10 == 0:
                    bench.say(f"{label}: {len(tally.from_last_output_ms)} trials, "
                              f"max {max(tally.from_last_output_ms or [0]):.0f} ms")
        bench.drive()
        injected = bench.inject(inject)  # policy alive
        bench.procs["policy"].kill()
        injected2 = bench.inject(inject)  # policy dead: only the hostile stream
        time.sleep(0.5)
        audit = audit_commands(bench.mon.commands())
        status = bench.actuation_status()
    finally:
        bench.close()
    out: dict[str, float] = {**policy.figures("policy"), **tracker.figures("perception")}
    out.update({k: injected[k] + injected2[k] for k in injected})
    out.update({f"cmd_{k}": v for k, v in audit.items()})
    out["invalid_outputs"] = sum(audit[k] for k in ("non_finite", "over_speed", "over_angular", "lateral", "reverse",
                                                   "over_accel", "over_angular_accel"))
    out["base_stop_time_s"] = Limits().max_linear / Limits().max_linear_accel
    for k in ("actuation_dropped_on_decode", "actuation/rejected_non_finite", "actuation/policy_out_of_range",
              "actuation/clamp/linear", "actuation/clamp/angular", "actuation/clamp/linear_accel",
              "actuation/clamp/angular_accel", "actuation/overruns", "actuation/cycle_ms_p99"):
        if k in status:
            out[k] = status[k]
    out["wall_s"] = time.monotonic() - t0
    return out


if __name__ == "__main__":
    import argparse
    import json

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=100)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    import logging

    logging.getLogger("splc.bus").setLevel(logging.ERROR)  # the monitor sees the injected NaN payloads too
    print(json.dumps(run(args.trials, args.quick, args.seed, log=True), sort_keys=True))
