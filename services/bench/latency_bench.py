"""Scan-to-command latency of the robot path through the emulated TurtleBot 4, for both ROS-over-Zenoh mappings.

Setup, per mapping (``rmw_zenoh`` with TwistStamped, ``bridge`` with Twist):
the shipped ``turtlebot-emulated`` profile through the launcher (``splc up``;
five processes: emulator, robot bridge, leg tracker, policy on tracked
pedestrians, actuation), on loopback ports of its own (multicast scouting
off), with one override: ``actuation.always_publish = true``, so that a robot
held at zero (a pedestrian inside the stop radius, the goal reached) still
commands every cycle and every scan has a command to be measured on. The
bench process is a client of the emulator's ROS-side router (it sees
``/scan`` and ``/cmd_vel`` as the robot's own ROS nodes would, CDR over
Zenoh) and a peer of the SPLC bus (tracks, policy actions, velocity
commands). It publishes nothing.

**Definition.** For each ``/scan`` the emulator publishes: the time from
its arrival at the bench on the ROS side (t0; the emulator's put plus one
loopback hop, the same hop the robot bridge sees) to the arrival at the bench
of the first ROS ``/cmd_vel`` computed from it (t5). "Computed from it" is
traced, not guessed by timing alone:

1. scan -> tracks: the leg tracker stamps its ``Pedestrians`` with the scan's
   stamp, which is the ``/scan`` header stamp (``stamp_source = "header"``
   in the emulated profile), so the tracks of scan s are the message whose
   ``stamp_ns`` equals s's header stamp (exactly: both sides compute it from
   the same decoded float);
2. tracks -> action: the policy copies the tracks' stamp into
   ``PolicyAction.perception_stamp_ns``; the first action carrying it;
3. action -> command: the actuation service does not name the action a
   command came from. Its ``VelocityCommand.stamp_ns`` is the cycle's start
   (after it read its inputs); the first command whose cycle started at or
   after the action was *published* (the bus attachment's stamp, taken by
   the policy just before its put: no process can have it earlier) is the
   first that can have used it. The actuation service runs a cycle as soon
   as a new action arrives (``react_to_actions``), a fraction of a
   millisecond after the put, often before the bench's own copy arrives, so
   the bench's arrival time would pair it with the *next* tick. A cycle
   that started between the put and the action's arrival at the actuation
   process is credited although it did not use the action; with the
   action-triggered cycle that one follows at once (well under a
   millisecond later), with the fixed loop alone
   (``--set actuation.react_to_actions=false``) the trace is then one 20 ms
   cycle short (at most the hop's share of the period: about 1 %). The
   action's arrival at the actuation process is taken as its arrival at the
   bench, or the cycle's start where that came first (the actuation process
   had it by then): both receive the same publication over loopback, a
   fraction of a millisecond after it was put;
4. command -> ROS ``/cmd_vel``: the robot bridge forwards commands in order
   (its subscription keeps only the newest, so under a stall it may skip
   one). A command is answered by the first ROS command that arrived after
   the command was published (a copy cannot come earlier), preferring,
   among the next few, one with the same (v, w); a command the bridge
   skipped is thereby answered by the next one it forwarded, which is what
   the robot got.

A scan none of whose steps can be traced is counted in ``..._untraced``, not
dropped silently. Every time is a wall-clock reading of this one machine
(``time.time_ns``; receipt times are taken in the Zenoh callback, before
decoding), so cross-process stamps compare without clock offsets.

**Figures** (``<mapping>_...``, ms, p50 / p99 / max over the traced scans):

* ``scan_to_cmd_ms``: t5 - t0, the end-to-end figure;
* ``actuation_hold_ms``: cycle start - action arrival (step 3), the time
  the newest action waits for the actuation cycle that takes it: 0-20 ms,
  about uniform, with the fixed 50 Hz loop alone; about zero with the
  action-triggered cycle;
* ``action_to_cycle_ms``: cycle start - the action's publication
  (``action_hop_ms + actuation_hold_ms``; it does not depend on the
  bench's receipt time);
* ``processing_ms``: ``scan_to_cmd`` minus that hold: the pure processing
  and transport chain (bridge in, tracker, policy, actuation cycle, bridge
  out, five loopback hops);
* ``scan_to_action_ms``: t0 to the action's arrival (what the actuation
  service has in hand, before its hold);
* stages, which add up to ``scan_to_cmd``; their ends are publish times
  (the bus attachment's stamp, taken by the publishing process just before
  its put) so that they do not carry the bench's own receive delays:
  ``bridge_in_ms`` (t0 -> the robot bridge publishes ``splc/tb4/scan``),
  ``tracker_ms`` (-> ``peds/tracked`` published: one hop, the leg tracker),
  ``policy_ms`` (-> ``policy/action`` published: one hop, the policy's
  tick; with ``tick_on_perception`` it computes on each tracks message),
  ``action_hop_ms`` (-> the action's arrival, step 3), ``actuation_hold_ms``,
  and
  ``cmd_out_ms`` (cycle start -> ROS ``/cmd_vel`` at the bench: the cycle,
  the SPLC hop, the bridge's clamp, CDR encoding and its put);
* ``emulator_scan_ms``: header stamp -> t0, the emulator rendering and
  encoding the scan (not our stack; informational);
* ``scan_to_cmd_count`` traced scans of ``scans`` in the window,
  ``untraced/<step>`` where a trace broke, ``ambiguous_cmd_pairing``
  (traced commands with no ROS command between them and the previous one:
  a skip or a stall in the robot bridge, where step 4 may be off by a
  cycle; a tick and an action-triggered cycle can come well under a
  millisecond apart, and the bridge then often forwards only the newer,
  which is what the robot got), ``cmd_rate_hz`` and ``cmd_gap_ms_min`` (SPLC commands per second
  in the window, and the shortest gap between two of them by their stamps:
  the action-triggered cycles are rate-limited, the base sees at most
  ``actuation/max_command_rate_hz``), and a few counters from the services'
  status (``actuation/cycles/action``: action-triggered cycles,
  ``actuation/actions_coalesced``, ``actuation/actions_rate_limited``,
  ``actuation/action_wait_ms_p99``: the service's own receipt-to-cycle
  time).

The bench is itself a Python process: an arrival it stamps may wait for
its GIL (about a millisecond at worst here), which is the resolution of
every figure that starts or ends at the bench.

**What is not measured.** The LiDAR's own latency (a real RPLIDAR stamps a
scan when its revolution ends, ~182 ms after its first beam) and the
robot's network hop (Wi-Fi to the RPi) and its DDS republisher; the emulator
is on loopback. Nor what happens after ``/cmd_vel`` (the Create 3 executes
it at its own 0.9 m/s^2).

**The 20 ms target.** With a fixed-rate 50 Hz actuation loop alone the
end-to-end figure includes the hold, up to one 20 ms period: p99
``scan_to_cmd`` is at least ~19.8 ms before any processing, so "p99 < 20 ms
end to end" cannot be met that way (measured: p50 / p99 about 15 / 26-29
ms, the processing chain 5-6 / 10-12 ms). The actuation service therefore
also runs a cycle on each new action (``react_to_actions``, rate-limited by
``action_min_interval_s``), which removes the hold; the 50 Hz tick stays
for the watchdog and steady republishing. The policy's own 10 Hz timer
would add up to another 100 ms: the profiles set
``policy.tick_on_perception = true`` for this reason. Figures measured on
the 2-core development machine are in docs/experiments.md ("The robot path: latency").

Numbers depend on the machine's load: five Python services and the bench
share its cores, and the bench's own receipt times carry its GIL.
"""
from __future__ import annotations

import bisect
import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from adapters.bus import Bus, BusConfig, RawSample, free_hub_port
from adapters.bus.stamps import parse_stamp
from adapters.turtlebot.cdr import CMD_VEL_TYPES, LASER_SCAN, RosCodec
from adapters.turtlebot.link import RosSubscriber
from adapters.turtlebot.ros_keys import RmwAttachment, RosMapping
from contracts import LaserScan, Pedestrians, PolicyAction, Qos, ServiceStatus, VelocityCommand, keys

ROBOT = "tb4"
SERVICES = ("emulator", "robot", "leg_tracker", "policy", "actuation")
MAPPINGS = {"rmw_zenoh": "TwistStamped", "bridge": "Twist"}
TARGET_P99_MS = 20.0
REPO = Path(__file__).resolve().parents[2]
STAGES = ("scan_to_cmd", "processing", "scan_to_action", "actuation_hold", "action_to_cycle", "bridge_in", "tracker",
          "policy", "action_hop", "cmd_out", "emulator_scan")



@dataclass
class TraceLog:
    """Everything the bench saw, raw, with receipt times (decoded after the run by :func:`trace`); fed by
    :func:`listen_ros` and :func:`listen_splc` while ``recording`` (``splc trial`` measures the same way)."""

    lock: threading.Lock = field(default_factory=threading.Lock)
    ros_scans: list[tuple[int, bytes]] = field(default_factory=list)
    ros_cmds: list[tuple[int, bytes]] = field(default_factory=list)
    splc: dict[str, list[RawSample]] = field(default_factory=lambda: {"scan": [], "tracked": [], "action": [], "cmd": []})
    recording: bool = False

    def ros(self, which: list[tuple[int, bytes]]) -> Any:
        def handler(payload: bytes, _att: RmwAttachment | None, rx_ns: int) -> None:
            if self.recording:
                with self.lock:
                    which.append((rx_ns, payload))
        return handler

    def raw(self, name: str) -> Any:
        def handler(raw: RawSample) -> None:
            if self.recording:
                with self.lock:
                    self.splc[name].append(raw)
        return handler


def listen_ros(log: TraceLog, ros: Bus, rmap: RosMapping, cmd_vel_type: str) -> None:
    """Record ``/scan`` and ``/cmd_vel`` as the robot's own ROS nodes see them: ``ros`` is a client of the robot's
    (the emulator's) zenoh router. Subscribe before :func:`listen_splc`, so that every command seen on the SPLC side
    is also seen forwarded."""
    RosSubscriber(ros.session, rmap, "/scan", LASER_SCAN, log.ros(log.ros_scans))
    RosSubscriber(ros.session, rmap, "/cmd_vel", CMD_VEL_TYPES[cmd_vel_type], log.ros(log.ros_cmds))


def listen_splc(log: TraceLog, splc: Bus, robot: str = ROBOT) -> None:
    """Record the robot path's SPLC streams that :func:`trace` follows a scan along."""
    for name, stream in (("scan", "scan"), ("tracked", "peds/tracked"), ("action", "policy/action"), ("cmd", "cmd_vel")):
        splc.subscribe_raw(keys.stream(robot, stream), log.raw(name), qos=Qos.LOSSLESS)


def percentiles(xs: list[float]) -> dict[str, float]:
    """p50, p99 and max (NaN for none)."""
    a = np.asarray(xs if xs else [math.nan], dtype=np.float64)
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)), "max": float(a.max())}


def _published(raw: RawSample) -> int:
    st = parse_stamp(raw.attachment)
    return st.stamp_ns if st is not None else raw.received_ns


def trace(log: TraceLog, distro: str, cmd_vel_type: str, window: tuple[int, int]) -> tuple[dict[str, list[float]], dict[str, int]]:
    """Per-scan stage times (ms) of the scans that arrived within ``window`` (ns), and the counts; see the module docstring."""
    codec = RosCodec(distro)
    msgtype = CMD_VEL_TYPES[cmd_vel_type]
    scans = [(rx, int(codec.decode_scan(p).stamp_s * 1e9)) for rx, p in log.ros_scans]  # as the robot bridge stamps it
    # SPLC messages: (publish time from the bus attachment, arrival at the bench)
    splc_scan: dict[int, tuple[int, int]] = {}
    for raw in log.splc["scan"]:
        splc_scan.setdefault(LaserScan.decode(raw.payload).stamp_ns, (_published(raw), raw.received_ns))
    tracked: dict[int, tuple[int, int]] = {}
    for raw in log.splc["tracked"]:
        tracked.setdefault(Pedestrians.decode(raw.payload).stamp_ns, (_published(raw), raw.received_ns))
    first_action: dict[int, tuple[int, int]] = {}
    for raw in log.splc["action"]:
        first_action.setdefault(PolicyAction.decode(raw.payload).perception_stamp_ns, (_published(raw), raw.received_ns))
    cmds = []
    for raw in log.splc["cmd"]:
        c = VelocityCommand.decode(raw.payload)
        st = parse_stamp(raw.attachment)
        cmds.append((c.stamp_ns, st.stamp_ns if st else raw.received_ns, c.linear_x, c.angular_z, st.seq if st else -1))
    cmds.sort(key=lambda c: c[4])  # publication order
    ros_cmds = []
    for rx, p in sorted(log.ros_cmds, key=lambda x: x[0]):
        t = codec.decode_twist(p, msgtype)
        ros_cmds.append((rx, t.linear_x, t.angular_z))
    ros_rx = [r[0] for r in ros_cmds]
    # SPLC command i -> the first ROS command that arrived after i was published (a copy cannot be earlier),
    # preferring, among the next few, one with i's values; a command the bridge skipped (its subscription
    # keeps only the newest) is thereby answered by the next one it forwarded, as the robot sees it.
    ros_of: list[int | None] = []
    ambiguous: list[bool] = []
    prev_idx = -1
    for _stamp, pub, v, w, _seq in cmds:
        idx = bisect.bisect_right(ros_rx, pub)
        k = next((n for n in range(idx, min(idx + 5, len(ros_cmds))) if ros_cmds[n][1] == v and ros_cmds[n][2] == w), idx)
        ros_of.append(k if k < len(ros_cmds) else None)
        ambiguous.append(idx == prev_idx)  # no ROS command came between the previous command and this one
        prev_idx = idx
    order = sorted(range(len(cmds)), key=lambda i: cmds[i][0])  # by cycle start (a clock re-anchor may reorder stamps)
    sorted_stamps = [cmds[i][0] for i in order]
    out: dict[str, list[float]] = {k: [] for k in STAGES}
    counts = {"scans": 0, "traced": 0, "no_tracks": 0, "no_action": 0, "no_cmd": 0, "no_ros_cmd": 0, "ambiguous": 0,
              "splc_cmds": len(cmds), "ros_cmds": len(ros_cmds), "window_cmds": 0, "cmd_gap_ns_min": -1}
    in_window = [s for s in sorted_stamps if window[0] <= s <= window[1]]
    counts["window_cmds"] = len(in_window)
    if len(in_window) > 1:
        counts["cmd_gap_ns_min"] = int(np.diff(np.asarray(in_window, dtype=np.int64)).min())
    ms = 1e-6
    for t0, header in scans:
        if not window[0] <= t0 <= window[1]:
            continue
        counts["scans"] += 1
        tr = tracked.get(header)
        if tr is None:
            counts["no_tracks"] += 1
            continue
        act = first_action.get(header)
        if act is None:
            counts["no_action"] += 1
            continue
        p_act, t_act = act
        pos = bisect.bisect_left(sorted_stamps, p_act)  # the first cycle that can have had it (step 3)
        if pos >= len(order):
            counts["no_cmd"] += 1
            continue
        i = order[pos]
        k = ros_of[i]
        if k is None:
            counts["no_ros_cmd"] += 1
            continue
        cycle, t5 = cmds[i][0], ros_cmds[k][0]
        t_act = min(t_act, cycle)  # the actuation process had the action by the cycle's start (step 3)
        counts["traced"] += 1
        counts["ambiguous"] += int(ambiguous[i])
        out["scan_to_cmd"].append((t5 - t0) * ms)
        out["actuation_hold"].append((cycle - t_act) * ms)
        out["action_to_cycle"].append((cycle - p_act) * ms)
        out["processing"].append(((t5 - t0) - (cycle - t_act)) * ms)
        out["scan_to_action"].append((t_act - t0) * ms)
        sc = splc_scan.get(header)
        if sc is not None:
            out["bridge_in"].append((sc[0] - t0) * ms)
            out["tracker"].append((tr[0] - sc[0]) * ms)
        out["policy"].append((p_act - tr[0]) * ms)
        out["action_hop"].append((t_act - p_act) * ms)
        out["cmd_out"].append((t5 - cycle) * ms)
        out["emulator_scan"].append((t0 - header) * ms)
    return out, counts


class _Up:
    """``splc up`` of the emulated profile on ports of its own; output drained and kept."""

    def __init__(self, run_dir: Path, mapping: str, cmd_vel_type: str, sets: tuple[str, ...]) -> None:
        self.hub, self.ros = f"tcp/127.0.0.1:{free_hub_port()}", f"tcp/127.0.0.1:{free_hub_port()}"
        profile = run_dir / "tb4-latency.toml"
        profile.write_text(f'extends = "turtlebot-emulated"\n[bus]\nhub = "{self.hub}"\n')
        args = [f'emulator.ros_listen=["{self.ros}"]', f'robot.ros_connect=["{self.ros}"]', "actuation.always_publish=true"]
        for svc in ("emulator", "robot"):
            args += [f"{svc}.ros_mapping={mapping}", f"{svc}.cmd_vel_type={cmd_vel_type}"]
        args += list(sets)
        self.lines: list[str] = []
        cmd = [sys.executable, "-m", "services.cli.main", "up", str(profile), "--run-dir", str(run_dir / "run")]
        self.p = subprocess.Popen([*cmd, *[a for s in args for a in ("--set", s)]],
                                  cwd=run_dir, env={**os.environ, "PYTHONPATH": str(REPO), "PYTHONUNBUFFERED": "1"},
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        threading.Thread(target=self._drain, daemon=True).start()

    def _drain(self) -> None:
        assert self.p.stdout is not None
        for line in self.p.stdout:
            self.lines.append(line.rstrip())

    def wait_ready(self, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while not any(f"all {len(SERVICES)} services healthy" in line for line in self.lines):
            if self.p.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError("splc up turtlebot-emulated did not become ready:\n" + "\n".join(self.lines[-40:]))
            time.sleep(0.05)

    def stop(self) -> int:
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGINT)
            try:
                return self.p.wait(timeout=60)
            except subprocess.TimeoutExpired:
                self.p.kill()
        return self.p.wait()


class _View:
    """``splc view`` on the profile's bus, with a Foxglove client subscribed to every channel (``--view``)."""

    def __init__(self, run_dir: Path, hub: str) -> None:
        from services.bench.foxglove_drain import FoxgloveDrain

        self.port = free_hub_port()
        self.p = subprocess.Popen([sys.executable, "-m", "services.view", "--hub", hub, "--robot", ROBOT, "--port", str(self.port),
                                   "--robot-radius", "0.17"], cwd=run_dir, env={**os.environ, "PYTHONPATH": str(REPO)},
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        self.client = FoxgloveDrain(f"ws://127.0.0.1:{self.port}", timeout_s=60.0)
        if not self.client.connected.wait(60.0):
            self.stop()
            raise RuntimeError("splc view did not accept a Foxglove client within 60 s")

    def stop(self) -> float:
        self.client.close()
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGINT)
            try:
                self.p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.p.kill()
        return float(self.client.messages)


def measure(mapping: str, duration_s: float, warmup_s: float = 2.0, sets: tuple[str, ...] = (), log: bool = False,
            view: bool = False) -> dict[str, float]:
    """One mapping: figures as in the module docstring, keys prefixed ``<mapping>_`` (``<mapping>_view_`` with
    ``view``: the same with ``splc view`` attached and a Foxglove client receiving every channel)."""
    cmd_vel_type = MAPPINGS[mapping]
    distro = "jazzy"
    prefix = f"{mapping}_view" if view else mapping
    viewer: _View | None = None
    viewed = 0.0
    with tempfile.TemporaryDirectory(prefix="splc-latency-") as tmp:
        up = _Up(Path(tmp), mapping, cmd_vel_type, sets)
        rec = TraceLog()
        splc = ros = None
        status: dict[str, dict[str, float]] = {}
        try:
            up.wait_ready(180)
            if view:
                viewer = _View(Path(tmp), up.hub)
            # the ROS side first, so that every command the bench sees on the SPLC side is also seen forwarded
            ros = Bus.open(BusConfig(mode="client", connect=(up.ros,), require_peers_s=10.0))
            listen_ros(rec, ros, RosMapping(mapping, 0, "", distro), cmd_vel_type)
            time.sleep(0.5)
            splc = Bus.open(BusConfig(hub=up.hub))
            listen_splc(rec, splc)
            time.sleep(0.5)
            rec.recording = True
            t_start = time.time_ns()
            if log:
                print(f"[latency-bench] {mapping}: recording {warmup_s + duration_s:.0f} s", file=sys.stderr, flush=True)
            time.sleep(warmup_s + duration_s + 0.5)
            rec.recording = False
            t_end = time.time_ns()
            for name in SERVICES:
                replies = splc.query(keys.service_query(name, "status"), timeout_s=3.0)
                if replies:
                    status[name] = ServiceStatus.decode(replies[0][1]).detail
        finally:
            for b in (splc, ros):
                if b is not None:
                    b.close()
            if viewer is not None:
                viewed = viewer.stop()
            code = up.stop()
        if code != 0:
            raise RuntimeError(f"splc up exited {code}:\n" + "\n".join(up.lines[-40:]))
    window = (t_start + int(warmup_s * 1e9), t_end - int(0.5e9))
    with rec.lock:
        stages, counts = trace(rec, distro, cmd_vel_type, window)
    out: dict[str, float] = {f"{prefix}_foxglove_messages": viewed} if view else {}
    for stage, xs in stages.items():
        for k, v in percentiles(xs).items():
            out[f"{prefix}_{stage}_ms_{k}"] = v
    out[f"{prefix}_scan_to_cmd_count"] = float(counts["traced"])
    out[f"{prefix}_scans"] = float(counts["scans"])
    out[f"{prefix}_untraced"] = float(counts["scans"] - counts["traced"])
    for k in ("no_tracks", "no_action", "no_cmd", "no_ros_cmd"):
        out[f"{prefix}_untraced/{k}"] = float(counts[k])
    out[f"{prefix}_ambiguous_cmd_pairing"] = float(counts["ambiguous"])
    out[f"{prefix}_splc_cmds"], out[f"{prefix}_ros_cmds"] = float(counts["splc_cmds"]), float(counts["ros_cmds"])
    span_s = (window[1] - window[0]) / 1e9
    out[f"{prefix}_cmd_rate_hz"] = counts["window_cmds"] / span_s if span_s > 0 else math.nan
    out[f"{prefix}_cmd_gap_ms_min"] = counts["cmd_gap_ns_min"] / 1e6 if counts["cmd_gap_ns_min"] >= 0 else math.nan
    for svc, key in (("leg_tracker", "scan_ms_p99"), ("policy", "infer_ms_p99"), ("policy", "perception_ticks"),
                     ("actuation", "cycle_ms_p99"), ("actuation", "overruns"), ("emulator", "cmd_rejected"),
                     ("actuation", "cycles/action"), ("actuation", "cycles/tick"), ("actuation", "actions_coalesced"),
                     ("actuation", "actions_rate_limited"), ("actuation", "action_wait_ms_p50"),
                     ("actuation", "action_wait_ms_p99"), ("actuation", "max_command_rate_hz")):
        if key in status.get(svc, {}):
            out[f"{prefix}_{svc}/{key}"] = status[svc][key]
    return out


def run(duration_s: float = 60.0, quick: bool = False, mappings: tuple[str, ...] = tuple(MAPPINGS), sets: tuple[str, ...] = (),
        log: bool = False, view: bool = False) -> dict[str, float]:
    """Both mappings one after the other, ``duration_s`` of scans each (``quick``: 8 s). ``view``: each mapping
    also with ``splc view`` and a Foxglove client attached, right after the run without, and the ratio of the p99s."""
    t0 = time.monotonic()
    seconds = min(duration_s, 8.0) if quick else duration_s
    out: dict[str, float] = {"duration_s": seconds, "target_p99_ms": TARGET_P99_MS}
    for m in mappings:
        if m not in MAPPINGS:
            raise ValueError(f"mapping {m!r} is not one of {list(MAPPINGS)}")
        out.update(measure(m, seconds, sets=sets, log=log))
        if view:
            out.update(measure(m, seconds, sets=sets, log=log, view=True))
            out[f"{m}_view_p99_ratio"] = out[f"{m}_view_scan_to_cmd_ms_p99"] / out[f"{m}_scan_to_cmd_ms_p99"]
    out["wall_s"] = time.monotonic() - t0
    return out


if __name__ == "__main__":
    import argparse
    import json

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="seconds of scans per mapping")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--mapping", action="append", choices=tuple(MAPPINGS), help="only this mapping (repeatable)")
    ap.add_argument("--set", action="append", default=[], metavar="SERVICE.KEY=VALUE", help="extra profile override")
    ap.add_argument("--view", action="store_true", help="also measure with splc view and a Foxglove client attached")
    a = ap.parse_args()
    print(json.dumps(run(a.duration, a.quick, tuple(a.mapping or MAPPINGS), tuple(a.set), log=True, view=a.view), sort_keys=True))
