"""``splc bench faults``: the fault figures of issue 15 that need longer runs than a test.

Every part runs real processes on a private loopback hub of its own:

* **recorder SIGTERM** (``recorder_term_*``): a publisher sends stamped messages at about 2 kHz; the
  recorder gets SIGTERM at a random moment. Loss = messages published before the signal that are not in the
  file. Promise: 0 in every trial.
* **recorder kill -9** (``recorder_kill_*``): the same with SIGKILL; the killed file is read by the fallback
  scan of its complete chunks. Loss = messages published before the kill that are not in it. Promise: at most
  one chunk or one second of messages, whichever is more (``recorder_kill_bound``).
* **launcher kill -9** (``launcher_kill_orphans``): ``splc up`` of a two-service profile is SIGKILLed; its
  services still running 5 s later are orphans. Promise: 0.
* **frozen services** (``frozen_*_stop_ms``): the realtime simulator, leg tracker, actuation and policy drive
  the robot; the actuation service, then the policy, is frozen with SIGSTOP. Time until the robot's odometry
  shows it stopped (speed under 0.02 m/s). Promise: under 1,000 ms. The simulator steps every 0.25 s, so the
  figure holds up to one step of the simulator's own delay.
* **oversize flood** (``oversize_*``): ten 50 MB payloads on the robot's stop key while it drives. Stall = the
  longest gap between the actuation service's own command stamps, less its 20 ms period; RSS growth of the
  actuation process. Promise: stall under 50 ms.
* **fuzzing** (``fuzz_*``): three fuzzing peers, one after another, send malformed payloads on every key
  each service subscribes to (the keys its status lists). Crashes = services gone; uncounted = payloads the
  services received but did not count (received, dropped as malformed or oversize, or superseded in a
  newest-only queue); RSS growth per service. Promise: 0 crashes, 0 uncounted, RSS growth under 10 MB.
"""
from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, Callable

import msgpack
import numpy as np

from adapters.bus import Bus, BusConfig, free_hub_port
from adapters.recording import iter_contracts
from adapters.recording.reader import RecordingUnfinished
from contracts import Blob, Odometry, keys
from services.bench.watchdog_bench import REPO, ROBOT, ServiceProcess, WatchdogBench, wait_until
from services.jobs.runner import service_status

STATUS_TIMEOUT_S = 3.0
"""A status query's wait: the services answer while they are being fuzzed."""
KILL_WINDOW_S = (0.5, 1.5)
"""A trial's signal lands at a random moment this long after the publisher started."""


def rss_mb(pid: int) -> float:
    """Resident memory of a process, MB (Linux ``/proc``)."""
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return math.nan


def alive(pid: int) -> bool:
    """Whether a process runs (a zombie waiting for its gone parent to reap it does not)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _cmdline(pid: int) -> str:
    try:
        cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        status = {k: v.strip() for k, v in (ln.split(":", 1) for ln in Path(f"/proc/{pid}/status").read_text().splitlines())}
        return f"{cmd} (state {status.get('State')}, ppid {status.get('PPid')}, pending {status.get('ShdPnd')})"
    except OSError:
        return "?"


def _stacks(pid: int) -> str:
    """Every thread's Python stack of a process that did not stop (py-spy, where installed): where it hangs."""
    import shutil

    spy = shutil.which("py-spy") or str(Path(sys.executable).with_name("py-spy"))
    try:
        return subprocess.run([spy, "dump", "--pid", str(pid)], capture_output=True, text=True, timeout=30).stdout
    except (OSError, subprocess.TimeoutExpired):
        return "(no py-spy)"


# ---------------------------------------------------------------------------------------------------------
# Recorder


def _recorder_trial(sig: int, rng: np.random.Generator, work: Path) -> dict[str, float]:
    cfg = BusConfig(hub=f"tcp/127.0.0.1:{free_hub_port()}")
    out = Path(tempfile.mkdtemp(dir=work))
    with Bus.open(cfg) as bus:
        rec = ServiceProcess("recorder", cfg.hub, "--keys", "splc/rec/**", "--out-dir", str(out))
        try:
            wait_until(lambda: keys.health("recorder") in bus.tokens(keys.HEALTH_ALL, 0.5), 60, "recorder health", 0.05)
            pub = bus.publisher(Blob, "splc/rec/blob")
            if not pub.wait_for_subscribers(20):
                raise RuntimeError("the recorder never subscribed")
            sent, stop = [0], threading.Event()
            body = b"m" * 200

            def send() -> None:
                while not stop.is_set():
                    pub.publish(Blob(index=sent[0], stamp_ns=time.time_ns(), data=body))
                    sent[0] += 1
                    time.sleep(0.0005)

            sender = threading.Thread(target=send, daemon=True)
            t0 = time.monotonic()
            sender.start()
            time.sleep(float(rng.uniform(*KILL_WINDOW_S)))
            before, elapsed = sent[0], time.monotonic() - t0
            rec.p.send_signal(sig)
            time.sleep(0.2)
            stop.set()
            sender.join(timeout=10)
            rec.p.wait(timeout=30)
        finally:
            rec.stop()
    indices = _recorded_indices(out)
    kept = sum(1 for i in indices if i < before)
    return {"loss": float(before - kept), "rate_hz": before / elapsed, "recorded": float(len(indices)),
            "prefix": float(indices == list(range(len(indices))))}


def _recorded_indices(out: Path) -> list[int]:
    """The Blob indices a trial's files hold, in file order. A file with no complete chunk holds none: a recorder
    killed before its first flush (0.5 s) leaves its file empty, and that trial lost everything sent."""
    indices: list[int] = []
    for path in sorted(out.glob("*.mcap")):
        try:
            indices += [m.index for _r, m in iter_contracts([path], Blob)]
        except RecordingUnfinished:
            pass
    return indices


def recorder_trials(trials: int, rng: np.random.Generator, work: Path, say: Callable[[str], None]) -> dict[str, float]:
    out: dict[str, float] = {}
    for name, sig in (("term", signal.SIGTERM), ("kill", signal.SIGKILL)):
        results = [_recorder_trial(sig, rng, work) for _ in range(trials)]
        losses = np.array([r["loss"] for r in results])
        rate = float(np.mean([r["rate_hz"] for r in results]))
        out[f"recorder_{name}_trials"] = float(trials)
        out[f"recorder_{name}_loss_max"] = float(losses.max())
        out[f"recorder_{name}_loss_mean"] = float(losses.mean())
        out[f"recorder_{name}_holes"] = float(sum(1 - r["prefix"] for r in results))  # a recording that is not a prefix
        out["recorder_rate_hz"] = rate
        say(f"recorder {name}: loss max {losses.max():.0f} over {trials} trials at {rate:.0f} msg/s")
    # the kill promise: one chunk (1 MiB of ~230-byte records) or one second of messages, whichever is more
    per_chunk = 1024 * 1024 / 230
    out["recorder_kill_bound"] = float(max(per_chunk, out["recorder_rate_hz"]))
    out["recorder_term_loss"] = out["recorder_term_loss_max"]
    return out


# ---------------------------------------------------------------------------------------------------------
# Launcher


def launcher_kill_trials(trials: int, work: Path, say: Callable[[str], None]) -> dict[str, float]:
    orphans = 0
    for k in range(trials):
        d = Path(tempfile.mkdtemp(dir=work))
        hub = f"tcp/127.0.0.1:{free_hub_port()}"
        profile = d / "two.toml"
        profile.write_text(f'description = "bench"\n[bus]\nhub = "{hub}"\n[launcher]\nready_timeout_s = 90\n'
                           '[[service]]\nmodule = "recorder"\n[service.config]\nkeys = ["splc/none/**"]\nout_dir = "rec"\n'
                           '[[service]]\nmodule = "actuation"\n[service.config]\nrobot = "r1"\n')
        up = subprocess.Popen([sys.executable, "-u", "-m", "services.cli.main", "up", str(profile), "--run-dir", str(d / "run")],
                              cwd=d, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                              env={**os.environ, "PYTHONPATH": str(REPO)})
        lines: list[str] = []
        threading.Thread(target=lambda: lines.extend(up.stdout), daemon=True).start()  # type: ignore[arg-type]
        wait_until(lambda: any("all 2 services healthy" in ln for ln in lines), 120, "splc up healthy", 0.05)
        pids = [int(m.group(1)) for ln in lines if (m := re.search(r"started \S+ .*pid (\d+)", ln))]
        up.kill()
        up.wait()
        time.sleep(5.0)
        left = [p for p in pids if alive(p)]
        orphans += len(left)
        for p in left:
            say(f"left running: pid {p}: {_cmdline(p)}\n{_stacks(p)}")
            os.kill(p, signal.SIGKILL)
        say(f"launcher kill {k + 1}/{trials}: {len(left)} of {len(pids)} services left running")
    return {"launcher_kill_trials": float(trials), "launcher_kill_orphans": float(orphans)}


# ---------------------------------------------------------------------------------------------------------
# Frozen services and the oversize flood, on the robot path of the watchdog bench


class _Odometry:
    def __init__(self, bus: Bus) -> None:
        self.samples: list[tuple[float, float]] = []  # (receipt time, speed)
        bus.subscribe(Odometry, keys.stream(ROBOT, Odometry.STREAM), self._on)

    def _on(self, r: Any) -> None:
        o = r.msg
        self.samples.append((time.monotonic(), math.hypot(o.vx, o.vy) + abs(o.wz) * 0.1))

    def stopped_after(self, t: float, below: float = 0.02, hold_s: float = 0.75) -> float | None:
        """The first receipt time after ``t`` from which the robot stays stopped for ``hold_s`` (a robot turning
        slowly, or between episodes, is not stopped for good)."""
        samples = [s for s in list(self.samples) if s[0] > t]
        for i, (when, speed) in enumerate(samples):
            if speed >= below:
                continue
            later = samples[i:]
            if later[-1][0] - when < hold_s:
                return None  # not decided yet
            if all(v < below for w, v in later if w - when <= hold_s):
                return when
        return None


def frozen_trials(bench: WatchdogBench, odo: _Odometry, trials: int, say: Callable[[str], None]) -> dict[str, float]:
    out: dict[str, float] = {}
    for victim in ("actuation", "policy"):
        times = []
        for _ in range(trials):
            bench.drive()
            pid = bench.procs[victim].p.pid
            frozen = time.monotonic()
            os.kill(pid, signal.SIGSTOP)
            wait_until(lambda: odo.stopped_after(frozen) is not None, 15, "the robot to stop")
            t = odo.stopped_after(frozen)
            assert t is not None
            times.append((t - frozen) * 1e3)
            bench.procs[victim].kill()  # SIGKILL ends a stopped process too
            bench.start(victim)
            bench.healthy(victim, 60)
        out[f"frozen_{victim}_stop_ms_max"] = float(max(times))
        out[f"frozen_{victim}_stop_ms_mean"] = float(np.mean(times))
        say(f"frozen {victim}: robot stopped after {max(times):.0f} ms at most ({trials} trials)")
    out["frozen_service_stop_ms"] = max(out["frozen_actuation_stop_ms_max"], out["frozen_policy_stop_ms_max"])
    return out


def oversize_flood(bench: WatchdogBench, say: Callable[[str], None], count: int = 10, size: int = 50_000_000) -> dict[str, float]:
    bench.drive()
    pid = bench.procs["actuation"].p.pid
    rss0 = rss_mb(pid)
    raw = bench.bus.raw_publisher(keys.stop(ROBOT), Blob.QOS)
    junk = msgpack.packb({"_c": "splc.StopCommand", "_v": 1, "reason": "x" * size})
    t0 = time.monotonic()
    for _ in range(count):
        raw.put_bytes(junk)
    t1 = time.monotonic()
    time.sleep(1.0)
    stamps = [c.stamp_ns for c in bench.mon.commands()]
    window = [s for s in stamps if s >= (time.time_ns() - int((time.monotonic() - t0 + 0.5) * 1e9))]
    gaps = np.diff(np.asarray(window, dtype=np.int64)) / 1e6 if len(window) > 1 else np.asarray([math.nan])
    period_ms = 20.0
    out = {"oversize_payloads": float(count), "oversize_payload_mb": size / 1e6, "oversize_send_s": t1 - t0,
           "oversize_max_cmd_gap_ms": float(gaps.max()), "oversize_stall_ms": float(max(0.0, gaps.max() - period_ms)),
           "oversize_rss_growth_mb": rss_mb(pid) - rss0}
    say(f"oversize flood: longest command gap {gaps.max():.0f} ms, RSS +{out['oversize_rss_growth_mb']:.0f} MB")
    return out


# ---------------------------------------------------------------------------------------------------------
# Fuzzing


def _fuzz_payloads(rng: np.random.Generator, n: int) -> list[bytes]:
    """Malformed payloads of the kinds the adversarial test sent: deep nesting, odd shapes, wrong types, junk."""
    kinds: list[Callable[[], bytes]] = [
        lambda: b"\x91" * 5000 + b"\x01",
        lambda: msgpack.packb({"_c": "splc.Odometry", "_v": 1, "x": [1, [2]]}),
        lambda: msgpack.packb({"_c": "splc.StopCommand", "_v": 1, "stamp_ns": -1, "stop": "yes"}),
        lambda: msgpack.packb({"_c": "x" * int(rng.integers(1, 20_000)), "_v": 1}),
        lambda: rng.bytes(int(rng.integers(1, 12_000))),
        lambda: msgpack.packb([1, 2, 3]),
        lambda: msgpack.packb({"_c": "splc.VelocityCommand", "_v": 99}),
        lambda: rng.bytes(1_000_000),  # past most keys' limits; large enough for Zenoh to fragment it
    ]
    return [kinds[i % len(kinds)]() for i in range(n)]


def _settle(pids: dict[str, int], tolerance_mb: float = 0.5, timeout_s: float = 30.0) -> None:
    """Wait until no process's RSS moved more than ``tolerance_mb`` over two seconds."""
    deadline = time.monotonic() + timeout_s
    last = {n: rss_mb(p) for n, p in pids.items()}
    while time.monotonic() < deadline:
        time.sleep(2.0)
        now = {n: rss_mb(p) for n, p in pids.items()}
        if all(abs(now[n] - last[n]) <= tolerance_mb for n in pids):
            return
        last = now


def fuzz(bench: WatchdogBench, rng: np.random.Generator, per_key: int, say: Callable[[str], None],
         peers: int = 3) -> dict[str, float]:
    names = ["leg_tracker", "actuation", "policy"]
    pids = {n: bench.procs[n].p.pid for n in names}
    _settle(pids)  # a service still warming up (first scans, first actions) is not growing because of the fuzzer
    control0 = {n: rss_mb(pid) for n, pid in pids.items()}
    time.sleep(3.0 * peers)  # as long as the fuzzing takes, without it: what normal traffic alone adds
    control = {n: rss_mb(pid) - control0[n] for n, pid in pids.items()}
    rss0 = {n: rss_mb(pid) for n, pid in pids.items()}
    sent = {n: 0 for n in names}
    before = {n: service_status(bench.bus, n, STATUS_TIMEOUT_S) for n in names}
    after_peer: dict[str, list[float]] = {n: [] for n in names}
    for peer in range(peers):  # each a new Zenoh session: a new peer of the mesh
        with Bus.open(bench.cfg) as fuzzer:
            wait_until(lambda: all(keys.health(n) in fuzzer.tokens(keys.HEALTH_ALL, 0.5) for n in names), 20,
                       "the fuzzer to see every service", 0.05)
            for n in names:
                st = service_status(fuzzer, n, STATUS_TIMEOUT_S) or service_status(fuzzer, n, STATUS_TIMEOUT_S)
                if st is None:
                    raise RuntimeError(f"{n} answers no status query: its subscribed keys are unknown")
                for key in [k[len("subscribes/"):] for k in st.detail if k.startswith("subscribes/")]:
                    pub = fuzzer.raw_publisher(key, Blob.QOS)
                    for payload in _fuzz_payloads(rng, per_key):
                        pub.put_bytes(payload)
                    sent[n] += per_key
            time.sleep(1.0)
        for n in names:
            if bench.procs[n].p.poll() is None:
                after_peer[n].append(rss_mb(bench.procs[n].p.pid) - rss0[n])
        say(f"fuzzing peer {peer + 1}/{peers} done: RSS growth " + ", ".join(f"{n} {v[-1]:.1f} MB" for n, v in after_peer.items() if v))
    time.sleep(1.0)
    out: dict[str, float] = {"fuzz_peers": float(peers), "fuzz_sent": float(sum(sent.values()))}
    crashes = uncounted = 0.0
    growth = []
    for n in names:
        if bench.procs[n].p.poll() is not None:
            crashes += 1
            continue
        st, st0 = service_status(bench.bus, n, STATUS_TIMEOUT_S), before[n]
        if st is None or st0 is None:
            crashes += 1
            continue
        # what the service accounted for beyond its normal traffic cannot be told apart from it: count only the
        # malformed side, which normal traffic never adds to
        counted = (st.dropped - st0.dropped) + (st.detail.get("superseded", 0.0) - st0.detail.get("superseded", 0.0))
        uncounted += max(0.0, sent[n] - counted)
        g = rss_mb(bench.procs[n].p.pid) - rss0[n]
        growth.append(g)
        out[f"fuzz_rss_growth_mb/{n}"] = g
    out["fuzz_control_rss_growth_mb"] = float(max(control.values()))
    out.update({"fuzz_crashes": crashes, "fuzz_uncounted": uncounted,
                "fuzz_rss_growth_mb": float(max(growth)) if growth else math.nan})
    say(f"fuzz: {crashes:.0f} crashes, {uncounted:.0f} uncounted, RSS growth max {out['fuzz_rss_growth_mb']:.1f} MB")
    return out


# ---------------------------------------------------------------------------------------------------------


def run(quick: bool = False, seed: int = 0, log: bool = True) -> dict[str, float]:
    """Every part above; ``quick``: 3 recorder trials of each kind, 1 launcher kill, 1 freeze of each service."""
    rng = np.random.default_rng(seed)

    def say(text: str) -> None:
        if log:
            print(f"[faults-bench] {text}", file=sys.stderr, flush=True)

    t0 = time.monotonic()
    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory(prefix="splc-faults-") as tmp:
        work = Path(tmp)
        out.update(recorder_trials(3 if quick else 20, rng, work, say))
        out.update(launcher_kill_trials(1 if quick else 3, work, say))
        bench = WatchdogBench(seed, log=False)
        try:
            odo = _Odometry(bench.bus)
            for what in ("sim", "leg_tracker", "actuation", "policy"):
                bench.start(what)
            bench.healthy("sim", 180)
            for what in ("leg_tracker", "actuation", "policy"):
                bench.healthy(what, 60)
            out.update(fuzz(bench, rng, 50 if quick else 500, say))
            out.update(oversize_flood(bench, say))
            out.update(frozen_trials(bench, odo, 1 if quick else 3, say))
        finally:
            bench.close()
    out["wall_s"] = time.monotonic() - t0
    return out
