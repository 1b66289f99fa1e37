"""A run directory: its step log (``steps.json``, reused by ``--resume``), its config
(``run.json``) and its manifest (config, git revision, package versions, artifact hashes)."""
from __future__ import annotations

import json
import os
import subprocess
import threading
import time
from importlib import metadata
from pathlib import Path
from typing import Any, Callable

from adapters.artifacts import sha256_file
from services.jobs.sizes import PipelineSizes
from services.report import plain
from contracts.errors import SplcError

def git_revision() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True,
                              cwd=Path(__file__).resolve().parents[2]).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def package_versions() -> dict[str, str]:
    names = ("eclipse-zenoh", "msgpack", "mcap", "numpy", "numba", "torch", "pymunk", "filterpy", "scipy", "rosbags", "matplotlib")
    out = {}
    for n in names:
        try:
            out[n] = metadata.version(n)
        except metadata.PackageNotFoundError:
            out[n] = "absent"
    return out


STEPS_FILE = "steps.json"
"""A run directory's step log: one entry per finished step, reused by --resume."""
CONFIG_FILE = "run.json"
"""A run directory's config: the sizes, world and data seed its steps were made with."""


class RunConfigError(SplcError, ValueError):
    """``--resume`` into a run directory made with other sizes, world or data seed."""


class Run:
    """A run directory with a step log; a finished step's outputs are reused on --resume.

    ``config`` (sizes, world, the seed of the shared data) is kept in ``run.json``: the steps of a
    directory are only reused by a run of the same config, so that ``splc pipeline --method hr
    --resume`` or ``splc compare --resume`` may add to a directory but a quick run never picks up a
    paper-sized step (nor the reverse). A directory from before ``run.json`` is taken as it is."""

    def __init__(self, root: Path, resume: bool, say: Callable[[str], None], config: dict[str, Any] | None = None) -> None:
        # absolute, so that the paths in steps.json (and in a cell sent to another machine) hold from anywhere
        self.root, self.resume, self.say = root.resolve(), resume, say
        self.steps: dict[str, dict[str, Any]] = {}
        self.lock = threading.Lock()  # steps may run in worker threads (splc compare)
        root = self.root
        self.state_file = root / STEPS_FILE
        config_file = root / CONFIG_FILE
        if config is not None:
            config = plain(config)
            if resume and config_file.exists():
                saved = json.loads(config_file.read_text())
                if saved != config:
                    detail = ", ".join(f"{k}: {there!r} there, {now!r} now" for k, there, now in _differences(saved, config))
                    raise RunConfigError(f"--resume: {root} was made with another config ({detail}); "
                                         "use another --out or the same settings")
        if resume and self.state_file.exists():
            self.steps = json.loads(self.state_file.read_text())
        root.mkdir(parents=True, exist_ok=True)
        if config is not None:
            config_file.write_text(json.dumps(config, indent=2, sort_keys=True))

    def step(self, name: str, fn: Callable[[], dict[str, Any]]) -> dict[str, Any]:
        if self.resume and name in self.steps:
            self.say(f"{name}: reusing {self.steps[name].get('out', '')}")
            return self.steps[name]
        self.say(f"{name} ...")
        t0 = time.perf_counter()
        result = fn()
        result["wall_s"] = time.perf_counter() - t0
        with self.lock:
            self.steps[name] = result
            # whole or not at all: a kill mid-write must not leave a cut log for --resume (nor for splc progress)
            tmp = self.state_file.with_name(self.state_file.name + ".tmp")
            tmp.write_text(json.dumps(self.steps, indent=2, default=str))
            os.replace(tmp, self.state_file)
        self.say(f"{name}: done in {result['wall_s']:.0f} s")
        return result


def manifest(run: Run, config: dict[str, Any], executor: Any = None) -> dict[str, Any]:
    """``executor`` (optional): where the cells ran (its ``describe()``)."""
    hashes: dict[str, str] = {}
    for p in sorted(run.root.rglob("*")):
        if p.is_file() and p.suffix in (".pt", ".npz", ".mcap") or p.name == "meta.json":
            hashes[str(p.relative_to(run.root))] = sha256_file(p)
    where = {"executor": executor.describe()} if executor is not None else {}
    return {"config": config, "git_revision": git_revision(), "packages": package_versions(), "artifacts": hashes,
            "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), **where}


def _differences(saved: dict[str, Any], config: dict[str, Any], prefix: str = "") -> list[tuple[str, Any, Any]]:
    """(dotted key, there, now) for each setting that differs, nested dicts (the sizes) by their own keys."""
    out = []
    for k in sorted(set(saved) | set(config)):
        there, now = saved.get(k), config.get(k)
        if isinstance(there, dict) and isinstance(now, dict) and k == "sizes":
            out += _differences(there, now, f"{prefix}{k}.")
        elif there != now:
            out.append((f"{prefix}{k}", there, now))
    return out


def run_config(sizes: PipelineSizes, world: str, data_seed: int) -> dict[str, Any]:
    """What a run directory's steps depend on besides the method, algorithm and RL seed (in the step names).
    How often resume points are written decides no number, so a directory may be resumed with another. Per-algorithm
    RL steps are kept only where they differ from ``rl_steps``, and left out when none do, so that a directory made
    before they existed still resumes."""
    numbers = {k: v for k, v in sizes.as_dict().items() if k not in ("resume_every", "algo_rl_steps")}
    own = {a: n for a, n in sorted(sizes.algo_rl_steps.items()) if n != sizes.rl_steps}
    if own:
        numbers["algo_rl_steps"] = own
    return {"sizes": numbers, "world": world, "data_seed": data_seed}
