"""``splc pipeline``: collect, label, reward, relabel, train and evaluate, each step its own
service processes over the bus through the launcher, ending in a run directory with the
results table, figures and a manifest (config, git revision, package versions, artifact hashes).
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import subprocess
import threading
import time
from importlib import metadata
from pathlib import Path
from typing import Any, Callable

PAPER_TABLE_III: dict[str, tuple[float, float, float, float]] = {  # success, collision, timeout, time s
    "HR-IQL": (0.934, 0.062, 0.004, 11.95), "HPR-IQL": (0.932, 0.068, 0.000, 11.10),
    "RPR-IQL": (0.922, 0.078, 0.000, 11.06), "SPLC-IQL": (0.946, 0.054, 0.000, 11.37),
    "HR-CQL": (0.364, 0.636, 0.000, 11.05), "HPR-CQL": (0.826, 0.174, 0.000, 10.86),
    "RPR-CQL": (0.862, 0.138, 0.000, 10.75), "SPLC-CQL": (0.954, 0.046, 0.000, 11.18),
    "HR-TD3BC": (0.824, 0.130, 0.046, 13.70), "HPR-TD3BC": (0.622, 0.070, 0.308, 16.74),
    "RPR-TD3BC": (0.790, 0.126, 0.084, 14.63), "SPLC-TD3BC": (0.906, 0.074, 0.020, 11.90),
}


@dataclasses.dataclass(frozen=True)
class PipelineSizes:
    transitions: int
    queries: int
    reward_steps: int
    reward_ensemble: int
    rl_steps: int
    reward_batch: int = 256
    encoder: str = "attention"
    eval_episodes: int = 500
    eval_every: int = 0
    periodic_episodes: int = 20
    keep_best: bool = False
    reward_validation: float = 0.0
    """Share of the reward's training queries that picks its logged state (validation accuracy, then loss)."""
    reward_patience: int = 0
    """Log steps (100 steps each) without a better validation score before the reward stops early (0: never)."""
    reward_action_frame: str = "world"
    """Frame of the actions the reward models read. Goal-frame actions rank the labels better but gave the quick
    profile a worse policy (82.6% against 90.8%, one seed each; docs/experiments.md, "What limits the reward's held-out accuracy")."""

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


SIZES = {
    # Fits the 20-minute budget on a 2-core machine (see docs/experiments.md, "The quick pipeline", for the measured run).
    # The reward model follows the reference's recipe there (batch 64, a few hundred steps): the Table II
    # batch of 256 runs at about 1.05 steps/s on 2 cores.
    # The policy uses the DeepSets encoder there (IQL about 28 steps/s on 2 cores; the attention encoder
    # about 7), and learns its actions in the goal frame (the trainer's default; docs/experiments.md, "What the policy needed").
    # Its policy is the best of the periodic evaluations (every 2k steps, 200 episodes on the validation
    # seeds 22000-22199, never the test cases): closed-loop success swings between nearby checkpoints.
    "quick": PipelineSizes(transitions=200_000, queries=800, reward_steps=300, reward_ensemble=1, rl_steps=24_000,
                           reward_batch=64, encoder="deepsets", eval_every=2000, periodic_episodes=200, keep_best=True),
    # The paper's sizes (Table II and Experiments): 500k transitions, 2,000 queries, 10,000 reward steps, 100,000 RL steps.
    # Same policy recipe as quick (DeepSets, best of the periodic evaluations): the attention encoder ran at
    # 7.4 IQL steps/s here (100k steps: ~3.8 h) and cloned the behaviour far worse (docs/experiments.md). About 2.6 h of
    # reward training (1.05 steps/s in the pipeline) plus ~60 min of IQL on 2 cores; --resume continues an
    # interrupted run, the reward from its last resume point (every 100 steps).
    # 10k steps at batch 256 are ~1,400 passes over 1,800 training queries, so the reward model keeps the
    # state that does best on a tenth of them (the reference code stops early at 96.8% training accuracy).
    # It stops once 2,000 steps have not improved on that state: in the first paper run validation peaked at
    # step 300 and its loss rose from step 500 while training accuracy went to 0.99 (1,300 steps).
    "paper": PipelineSizes(transitions=500_000, queries=2000, reward_steps=10_000, reward_ensemble=1, rl_steps=100_000,
                           encoder="deepsets", eval_every=5000, periodic_episodes=200, keep_best=True,
                           reward_validation=0.1, reward_patience=20),
}

REWARD_NORMALISATION = "zscore"
LEARNED_REWARD_SCALE = 0.1
"""The z-scored learned rewards enter the RL update at std 0.1: at std 1, IQL's advantage weights
exp(beta * A) concentrate on few transitions and the policy fell apart (quick data, 200 test episodes:
39.8% at scale 1 and 15k steps, 80% at scale 0.1 and 20k steps; docs/experiments.md, "What the policy needed")."""
METHOD_LABELS = {"splc": ("splc", "splc"), "hpr": ("hpr", "hpr"), "rpr": ("hpr", "rpr")}  # method -> (label set, reward method)


def sha256_of(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def git_revision() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True,
                              cwd=Path(__file__).resolve().parents[1]).stdout.strip()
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


class RunConfigError(ValueError):
    """``--resume`` into a run directory made with other sizes, world or data seed."""


class Run:
    """A run directory with a step log; a finished step's outputs are reused on --resume.

    ``config`` (sizes, world, the seed of the shared data) is kept in ``run.json``: the steps of a
    directory are only reused by a run of the same config, so that ``splc pipeline --method hr
    --resume`` or ``splc compare --resume`` may add to a directory but a quick run never picks up a
    paper-sized step (nor the reverse). A directory from before ``run.json`` is taken as it is."""

    def __init__(self, root: Path, resume: bool, say: Callable[[str], None], config: dict[str, Any] | None = None) -> None:
        self.root, self.resume, self.say = root, resume, say
        self.steps: dict[str, dict[str, Any]] = {}
        self.lock = threading.Lock()  # steps may run in worker threads (splc compare)
        self.state_file = root / "steps.json"
        config_file = root / "run.json"
        if config is not None:
            config = _plain(config)
            if resume and config_file.exists():
                saved = json.loads(config_file.read_text())
                if saved != config:
                    changed = sorted(k for k in set(saved) | set(config) if saved.get(k) != config.get(k))
                    detail = ", ".join(f"{k}: {saved.get(k)!r} there, {config.get(k)!r} now" for k in changed)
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
            self.state_file.write_text(json.dumps(self.steps, indent=2, default=str))
        self.say(f"{name}: done in {result['wall_s']:.0f} s")
        return result


def shared_data(run: Run, sizes: PipelineSizes, world: str, methods: list[str], seed: int,
                device: str = "cpu") -> dict[str, Any]:
    """Dataset, label sets, reward models and every reward column, shared by all trainings; the reward
    models train on ``device``."""
    from services.collect import collect
    from services.label import label
    from services.learning_jobs import relabel, train_reward

    root = run.root
    col = run.step("collect", lambda: {"out": str(root / "collect"), **_plain(collect(world, sizes.transitions, root / "collect", progress=False))})
    dataset = Path(col["out"]) / "dataset"
    data_dir = root / "data"
    for label_set in sorted({METHOD_LABELS[m][0] for m in methods if m in METHOD_LABELS}):
        run.step(f"label-{label_set}", lambda ls=label_set: {"out": str(root / "labels" / ls), **_plain(
            label(dataset, ls, sizes.queries, root / "labels" / ls, seed=seed))})
    columns = {}
    for m in methods:
        if m == "hr":
            r = run.step("relabel-hr", lambda: _job_result(relabel(dataset, data_dir, "hr")))
            columns[m] = r
            continue
        label_set, reward_method = METHOD_LABELS[m]
        rw = run.step(f"reward-{m}", lambda lbl=label_set, rm=reward_method: _job_result(train_reward(
            root / "labels" / lbl, root / "reward" / rm, rm, dataset, steps=sizes.reward_steps, ensemble=sizes.reward_ensemble,
            batch_size=sizes.reward_batch, validation_fraction=sizes.reward_validation,
            action_frame=sizes.reward_action_frame, patience=sizes.reward_patience, seed=seed, device=device)))
        # A Bradley-Terry model on equal-length segments cannot see a constant added to every step's reward,
        # yet the offline RL return depends on it through episode ends (a positive offset rewards surviving
        # to the time limit). z-scoring fixes the offset at zero; measured in the first quick runs
        # (docs/experiments.md, "Earlier: the reward's offset").
        columns[m] = run.step(f"relabel-{m}", lambda rm=reward_method, model=rw["outputs"]["model"]: _job_result(
            relabel(dataset, data_dir, rm, Path(model), normalise=REWARD_NORMALISATION)))
    return {"dataset": str(dataset), "data": str(data_dir), "columns": columns, "collect": col}


def train_and_evaluate(run: Run, sizes: PipelineSizes, world: str, method: str, algo: str, seed: int, data_dir: Path,
                       instance: str = "", threads: int = 0, device: str = "cpu") -> dict[str, Any]:
    """``instance`` and ``threads``: see :func:`services.learning_jobs.train_policy` (concurrent cells);
    ``device``: the trainer's torch device."""
    from services.evaluate import evaluate
    from services.learning_jobs import train_policy

    tag = f"{method}-{algo}-s{seed}"
    tr = run.step(f"train-{tag}", lambda: _job_result(train_policy(
        data_dir, run.root / "policy" / tag, algo, method, sizes.rl_steps, sizes.eval_every, world, seed=seed,
        encoder=sizes.encoder, instance=instance, threads=threads, eval_episodes=sizes.periodic_episodes, device=device,
        keep_best=sizes.keep_best and sizes.eval_every > 0,
        reward_scale=1.0 if method in ("hr", "env") else LEARNED_REWARD_SCALE)))
    label = f"{method.upper()}-{algo.upper()}"
    ev = run.step(f"evaluate-{tag}", lambda: {"out": str(run.root / "eval" / tag), **_plain(evaluate(
        tr["outputs"]["policy"], run.root / "eval" / tag, sizes.eval_episodes, world, label=label, instance=instance))})
    return {"method": method, "algo": algo, "seed": seed, "label": label, "policy": tr["outputs"]["policy"], "eval": ev}


def _job_result(msg: Any) -> dict[str, Any]:
    return {"outputs": dict(msg.outputs), "metrics": dict(msg.metrics), "out": next(iter(msg.outputs.values()), "")}


def _plain(d: Any) -> Any:
    return json.loads(json.dumps(d, default=str))


def manifest(run: Run, config: dict[str, Any]) -> dict[str, Any]:
    hashes: dict[str, str] = {}
    for p in sorted(run.root.rglob("*")):
        if p.is_file() and p.suffix in (".pt", ".npz", ".mcap") or p.name == "meta.json":
            hashes[str(p.relative_to(run.root))] = sha256_of(p)
    return {"config": config, "git_revision": git_revision(), "packages": package_versions(), "artifacts": hashes,
            "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}


def run_config(sizes: PipelineSizes, world: str, data_seed: int) -> dict[str, Any]:
    """What a run directory's steps depend on besides the method, algorithm and RL seed (in the step names)."""
    return {"sizes": sizes.as_dict(), "world": world, "data_seed": data_seed}


def pipeline(profile: str, out: Path, world: str = "reference", algo: str = "iql", method: str = "splc", seed: int = 0,
             resume: bool = False, say: Callable[[str], None] = print, device: str = "cpu") -> dict[str, Any]:
    from services.evaluate import evaluate
    from services.evaluator.service import results_markdown

    sizes = SIZES[profile]
    run = Run(out, resume, say, run_config(sizes, world, seed))
    t0 = time.perf_counter()
    shared = shared_data(run, sizes, world, [method], seed, device=device)
    trained = train_and_evaluate(run, sizes, world, method, algo, seed, Path(shared["data"]), device=device)
    behaviour = run.step("evaluate-behaviour", lambda: {"out": str(out / "eval" / "behaviour"), **_plain(evaluate(
        "behaviour", out / "eval" / "behaviour", sizes.eval_episodes, world, label="behaviour (dataset policy)"))})
    # This run's policy first, then any other policies evaluated in this directory (an earlier
    # ``--method hr --resume``, a compare's cells), then the behaviour policy: one table for the directory.
    others = [v for k, v in run.steps.items() if k.startswith("evaluate-") and k not in (f"evaluate-{trained['method']}-{algo}-s{seed}",
                                                                                          "evaluate-behaviour")]
    rows = [trained["eval"], *others, behaviour]
    labels = [r.get("method", "") for r in rows]
    wall = time.perf_counter() - t0
    results = {"profile": profile, "world": world, "sizes": sizes.as_dict(), "wall_s": wall, "methods": rows,
               "paper": {k: dict(zip(("success", "collision", "timeout", "nav_time_s"), v)) for k, v in PAPER_TABLE_III.items()
                         if k in labels},
               "steps": {k: v.get("wall_s", 0.0) for k, v in run.steps.items()}}
    (out / "results.json").write_text(json.dumps(results, indent=2, default=str))
    paper_rows = [{"method": f"{k} (paper)", "success": v[0], "collision": v[1], "timeout": v[2], "nav_time_s": v[3],
                   "path_length_m": float("nan"), "discomfort": float("nan"), "min_separation_m": float("nan"), "jerk": float("nan")}
                  for k, v in PAPER_TABLE_III.items() if k in labels]
    steps_s = sum(v.get("wall_s", 0.0) for v in run.steps.values())
    (out / "results.md").write_text(f"# splc pipeline ({profile}, {world})\n\n" + results_markdown(rows + paper_rows)
                                    + f"\nWall time: {wall / 60:.1f} min; the directory's steps took {steps_s / 60:.1f} min"
                                    + " (several at once in a compare, and over several runs with --resume).\n")
    _figures(out, [(r.get("method", ""), Path(r["out"]) / "trajectories") for r in rows])
    (out / "manifest.json").write_text(json.dumps(manifest(run, {"profile": profile, "world": world, "algo": algo,
                                                                  "method": method, "seed": seed, "device": device, **sizes.as_dict()}), indent=2))
    return results


def _figures(out: Path, panels: list[tuple[str, Path]]) -> None:
    """Fig. 4 style: the methods side by side on the same test cases."""
    from services.render import render_comparison

    figs = out / "figures"
    figs.mkdir(exist_ok=True)
    usable = [(label, p) for label, p in panels if (p / "meta.json").exists()]
    if not usable:
        return
    for case in range(3):
        try:
            render_comparison([(label, str(p), case) for label, p in usable], figs / f"test_case_{case}.png",
                              title=f"test case {case} (seed {1000 + case})")
        except ValueError:
            continue
