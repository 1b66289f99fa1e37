"""``splc up``: start each service of a profile as its own process and supervise them.

The launcher opens its own bus session first (so in the embedded default it is
the loopback hub), starts the services, waits until each declares its health
token, streams their logs with a name prefix, applies the restart policy when
one dies, and stops everything cleanly on Ctrl-C or SIGTERM.

Each service gets its bus once, in the ``bus`` table of its config file (``run/config/<name>.json``), not
in the environment as well: the file is the one place a service reads its settings from, it is kept in
the run directory (the exact bus of every process can be read, and a service rerun by hand with
``--config``), it is checked with the same errors naming the setting as every other field, and unlike an
environment variable it does not leak into whatever the service itself starts.
"""
from __future__ import annotations

import ctypes
import dataclasses
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

from adapters.bus import Bus, BusError
from contracts import keys
from services.launcher.profile import Profile, ServiceSpec
from services.runtime.memory import service_environment

if TYPE_CHECKING:
    from services.launcher.security import SecuritySpec

_PR_SET_PDEATHSIG = 1
_libc = ctypes.CDLL(None, use_errno=True) if sys.platform.startswith("linux") else None


def die_with_parent() -> None:
    """In a new service process, before it runs: SIGTERM when the launching thread's process dies, even by SIGKILL.

    A launcher killed outright (a Ray node lost under a cell, ``kill -9`` of ``splc up``) would otherwise leave its
    services running, each its own session, holding the hub's port and the CPU. Linux only; elsewhere a no-op.
    The launcher starts and restarts services from the thread that supervises them, which lives as long as they do."""
    if _libc is not None:
        _libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)


EXIT_MEANING = {2: "invalid configuration", 3: "could not join the bus (endpoint or credentials)"}


@dataclasses.dataclass
class Child:
    spec: ServiceSpec
    proc: subprocess.Popen[bytes]
    started: float
    restarts: int = 0
    healthy: bool = False
    done: bool = False
    exit_code: int | None = None
    token_lost_at: float | None = None  # its health token went while the process ran (monotonic time)


ROBOT_PATH = ("actuation", "policy", "leg_tracker", "robot")
"""Modules whose freezing may leave a robot moving on stale commands: the launcher stops the robot first. They
run until stopped, never end on their own, so a token lost while one runs means it froze."""
FROZEN_GRACE_S = 0.5
"""A robot-path process still running this long after its health token went (its session's lease ran out:
frozen, or a deadlock that starved Zenoh's threads) is taken for frozen. Any other service, which may be ending its
job (its bus closed, the interpreter still tearing down torch), gets the launcher's stop timeout instead."""
TAKEN_QUERY_S = 0.5
"""How long the launcher asks the bus for live services of its profile's names before it starts its own."""


class Launcher:
    def __init__(self, profile: Profile, run_dir: Path, overrides: dict[str, dict[str, Any]] | None = None,
                 out: TextIO = sys.stdout) -> None:
        self.profile, self.run_dir, self.out = profile, run_dir, out
        self.overrides = overrides or {}
        self.children: dict[str, Child] = {}
        self._pumps: dict[str, tuple[threading.Thread, Path]] = {}
        self.stop_requested = threading.Event()
        self._print_lock = threading.Lock()
        self._health: dict[str, bool] = {}
        self.bus: Bus | None = None
        self.failure: str = ""
        self._security: SecuritySpec | None = None  # a profile's [security], once its files are prepared

    # -- output ---------------------------------------------------------------------
    def say(self, text: str) -> None:
        with self._print_lock:
            print(f"{'launcher':>12} | {text}", file=self.out, flush=True)

    def _pump(self, name: str, stream: Any, logfile: Path) -> None:
        with open(logfile, "ab") as log:
            for line in iter(stream.readline, b""):
                log.write(line)
                log.flush()
                with self._print_lock:
                    print(f"{name:>12} | {line.decode(errors='replace').rstrip()}", file=self.out, flush=True)

    # -- lifecycle ------------------------------------------------------------------
    def _on_token(self, key: str, alive: bool) -> None:
        try:
            name = keys.service_of_health_key(key)
        except ValueError:
            return
        was = self._health.get(name)
        self._health[name] = alive
        child = self.children.get(name)
        if child is not None:
            child.healthy = alive
            if alive:
                child.token_lost_at = None
            elif was and child.proc.poll() is None and not self.stop_requested.is_set():
                child.token_lost_at = time.monotonic()  # acted on by check_children, on the launcher's thread

    def _config_file(self, spec: ServiceSpec) -> Path:
        cfg = {**spec.config, **self.overrides.get(spec.name, {}), "name": spec.name}
        if self._security is not None and spec.module == "recorder":
            from services.launcher.security import recorder_keys
            from services.recorder.recorder import RecorderConfig

            wanted = cfg.get("keys", list(RecorderConfig.keys))
            cfg["keys"] = recorder_keys(wanted.split(",") if isinstance(wanted, str) else list(wanted), self._security)
        bus = dataclasses.asdict(self.profile.bus_for(spec))
        path = self.run_dir / "config" / f"{spec.name}.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({**cfg, "bus": {k: list(v) if isinstance(v, tuple) else v for k, v in bus.items()}}, indent=2))
        return path

    def _spawn(self, spec: ServiceSpec) -> subprocess.Popen[bytes]:
        cfg = self._config_file(spec)
        # -u: unbuffered output, so that each log line reaches the pump (and a crash's last words the log) at once
        cmd = [sys.executable, "-u", "-m", f"services.{spec.module}", "--config", str(cfg), *spec.args]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                env=service_environment(spec.module, os.environ),
                                start_new_session=True,  # our own signals only; Ctrl-C reaches us
                                preexec_fn=die_with_parent)
        logdir = self.run_dir / "logs"
        logdir.mkdir(parents=True, exist_ok=True)
        pump = threading.Thread(target=self._pump, args=(spec.name, proc.stdout, logdir / f"{spec.name}.log"), daemon=True)
        pump.start()
        self._pumps[spec.name] = (pump, logdir / f"{spec.name}.log")
        return proc

    def _exit_reason(self, name: str, code: int) -> str:
        """" (meaning): last log line" for a child that exited with ``code``: a bad config's message names the field."""
        reason = f" ({EXIT_MEANING[code]})" if code in EXIT_MEANING else ""
        pump, logfile = self._pumps.get(name, (None, None))
        if pump is None or logfile is None:
            return reason
        pump.join(timeout=2.0)  # the child has exited: its output ends soon
        try:
            lines = [ln.strip() for ln in logfile.read_text(errors="replace").splitlines() if ln.strip()]
        except OSError:
            return reason
        return f"{reason}: {lines[-1][:300]}" if lines else reason

    def _apply_security(self) -> None:
        """Generate TLS, credentials and ACL configs; every process's bus then points at its own file."""
        from services.launcher.security import SecuritySpec, prepare

        spec = SecuritySpec.from_table(self.profile.security, str(self.profile.path))
        self._security = spec
        buses = prepare(spec, [s.name for s in self.profile.services])
        specs = tuple(dataclasses.replace(s, bus={**buses.get(s.name, {}), **s.bus}) for s in self.profile.services)
        self.profile = dataclasses.replace(self.profile, services=specs,
                                           launcher_bus={**buses["launcher"], **self.profile.launcher_bus})
        self.say(f"secured: TLS on {spec.endpoint}, per-service credentials and ACL in {spec.dir}")

    def start(self) -> None:
        """Routers first (others connect through them), then the launcher's session, then the rest."""
        self.run_dir.mkdir(parents=True, exist_ok=True)
        if self.profile.security:
            self._apply_security()
        routers = [s for s in self.profile.services if self.profile.bus_for(s).mode == "router"]
        for spec in routers:
            self._start_child(spec)
        bus_cfg = self.profile.bus_with(self.profile.launcher_bus)
        if routers and bus_cfg.mode != "router":
            bus_cfg = dataclasses.replace(bus_cfg, require_peers_s=max(bus_cfg.require_peers_s, 10.0))
        try:
            self.bus = Bus.open(bus_cfg)
        except BusError as exc:
            raise BusError(f"launcher cannot join the bus: {exc}") from None
        taken = self._names_taken({s.name for s in self.profile.services if s not in routers})
        if taken:  # their health tokens would pass for our children's, and their results for ours
            self.bus.close()
            self.bus = None
            raise BusError(f"{', '.join(taken)} already running on this bus ({bus_cfg.hub}): another "
                           "job or `splc up`? Stop it, or give this run a hub of its own (SPLC_HUB=tcp/127.0.0.1:PORT)")
        self.bus.watch_tokens(keys.HEALTH_ALL, self._on_token)
        for spec in self.profile.services:
            if spec not in routers:
                self._start_child(spec)

    def _names_taken(self, names: set[str]) -> list[str]:
        """Which of ``names`` a live service on the bus already holds (its health token). A fresh peer meets the
        others through the hub's gossip within tens of milliseconds: until then a query finds nothing, so it asks
        again for :data:`TAKEN_QUERY_S`."""
        assert self.bus is not None
        deadline = time.monotonic() + TAKEN_QUERY_S
        while True:
            held = set()
            for key in self.bus.tokens(keys.HEALTH_ALL, timeout_s=TAKEN_QUERY_S):
                try:
                    held.add(keys.service_of_health_key(key))
                except ValueError:
                    continue
            if held & names or time.monotonic() > deadline:
                return sorted(held & names)
            time.sleep(0.05)

    def _start_child(self, spec: ServiceSpec) -> None:
        self.children[spec.name] = Child(spec, self._spawn(spec), time.monotonic())
        self.say(f"started {spec.name} (python -m services.{spec.module}, pid {self.children[spec.name].proc.pid})")

    def wait_ready(self) -> bool:
        deadline = time.monotonic() + self.profile.policy.ready_timeout_s
        while time.monotonic() < deadline and not self.stop_requested.is_set():
            for name, child in self.children.items():
                if not child.healthy and self._health.get(name):
                    child.healthy = True
                if child.proc.poll() is not None and not child.healthy:
                    code = child.proc.returncode
                    if code == 0:  # a job that finished before its health token reached us: it ran, and is done
                        child.healthy = True
                        continue
                    self.failure = f"{name} exited with {code} before it was ready" + self._exit_reason(name, code)
                    self.say(self.failure)
                    return False
            if all(c.healthy for c in self.children.values()):
                self.say(f"all {len(self.children)} services healthy: {', '.join(self.children)}")
                self._check_acl()
                return True
            time.sleep(0.05)
        missing = [n for n, c in self.children.items() if not c.healthy]
        if missing:
            self.failure = f"not healthy after {self.profile.policy.ready_timeout_s:.0f} s: {', '.join(missing)}"
            self.say(self.failure)
            return False
        return True

    def _check_acl(self) -> None:
        """Secured profiles: name every service that publishes outside its grant (the router drops it silently)."""
        if not self.profile.security or self.bus is None:
            return
        from contracts import ContractError, ServiceStatus
        from services.launcher.security import SecuritySpec, acl_violations

        spec = SecuritySpec.from_table(self.profile.security, str(self.profile.path))
        for name in self.children:
            if name == spec.router:
                continue
            for _k, payload in self.bus.query(keys.service_query(name, "status"), timeout_s=2.0):
                try:
                    st = ServiceStatus.decode(payload)
                except ContractError:
                    continue
                published = [k[len("publishes/"):] for k in st.detail if k.startswith("publishes/")]
                for key in acl_violations(spec, name, published):
                    self.say(f"ACL: {name} publishes on {key}, outside its grant: the router delivers none of it")

    def supervise(self) -> int:
        """Run until stopped, a stop-all exit, or a failure the policy does not absorb."""
        while not self.stop_requested.is_set():
            result = self.check_children()
            if result is not None:
                return result
            time.sleep(0.1)
        return 0

    def check_children(self) -> int | None:
        """One supervision round: restarts per policy; an exit code once the profile is over."""
        policy = self.profile.policy
        active = 0
        for name, child in self.children.items():
            if child.done:
                continue
            self._end_if_frozen(name, child)
            code = child.proc.poll()
            if code is None:
                active += 1
                continue
            child.exit_code = code
            wants_restart = child.spec.restart == "always" or (child.spec.restart == "on-failure" and code != 0)
            if wants_restart and child.restarts < policy.max_restarts:
                delay = policy.restart_backoff_s * 2 ** child.restarts
                self.say(f"{name} exited with {code}; restart {child.restarts + 1}/{policy.max_restarts} in {delay:.1f} s")
                time.sleep(delay)
                child.restarts += 1
                child.proc, child.started, child.healthy = self._spawn(child.spec), time.monotonic(), False
                active += 1
                continue
            child.done = True
            if code != 0:
                self.failure = f"{name} failed with exit code {code}" + self._exit_reason(name, code)
                self.say(self.failure + "; stopping all")
                return 1
            self.say(f"{name} finished")
            if child.spec.exit == "stop-all":
                self.say(f"{name} is the profile's job: stopping the others")
                return 0
        return 0 if active == 0 else None

    def _end_if_frozen(self, name: str, child: Child) -> None:
        """A running process without its token: stop its robot first (robot path), then kill it; the restart
        policy then applies to it as to any failed service."""
        lost = child.token_lost_at
        if lost is None or self.stop_requested.is_set() or child.proc.poll() is not None:
            return
        grace = FROZEN_GRACE_S if child.spec.module in ROBOT_PATH else self.profile.policy.stop_timeout_s
        if time.monotonic() - lost < grace:
            return
        child.token_lost_at = None
        robot = child.spec.config.get("robot") if child.spec.module in ROBOT_PATH else None
        if robot and self.bus is not None:
            from contracts import StopCommand

            self.bus.publisher(StopCommand, keys.stop(robot)).publish(
                StopCommand(stamp_ns=time.time_ns(), stop=True, reason=f"launcher: {name} froze"))
            self.say(f"{name}: health token lost while its process runs (frozen): robot {robot} stopped; the stop "
                     f"holds until released (StopCommand stop=false on {keys.stop(robot)})")
        else:
            self.say(f"{name}: health token lost while its process runs (frozen)")
        self.say(f"{name}: killing it (pid {child.proc.pid})")
        child.proc.kill()
        child.proc.wait()

    def stop_all(self) -> None:
        running = [c for c in self.children.values() if c.proc.poll() is None]
        for child in reversed(running):
            child.proc.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + self.profile.policy.stop_timeout_s
        for child in reversed(running):
            try:
                child.proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                self.say(f"{child.spec.name} ignored SIGTERM for {self.profile.policy.stop_timeout_s:.0f} s: killing it")
                child.proc.kill()
                child.proc.wait()
        for child in running:
            self.say(f"{child.spec.name} stopped (exit {child.proc.returncode})")
        if self.bus is not None:
            self.bus.close()
            self.bus = None

    def run(self) -> int:
        """Start, wait until healthy, supervise, and always stop everything."""
        def on_signal(signum: int, _frame: object) -> None:
            self.say(f"received {signal.Signals(signum).name}: stopping all services")
            self.stop_requested.set()

        previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            try:
                self.start()
            except BusError as exc:
                self.failure = str(exc)
                self.say(self.failure)
                return 1
            if not self.wait_ready():
                return 1
            return self.supervise()
        finally:
            self.stop_all()
            for s, h in previous.items():
                signal.signal(s, h)
