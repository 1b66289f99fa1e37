"""Runs a policy on the fixed test cases (seeds 1000-1499) through a simulator serving requests.

The evaluator runs its policy on the plan's episodes through the simulator
client (:mod:`services.sim.client`: RunRequest, an answer to every WorldsState,
a trace of every episode, done when every episode has ended), then writes
results.json and results.md and publishes EvaluationFinished.

``perception``: ``truth`` (default) feeds the policy the simulator's observation
of the true pedestrians; ``tracker`` asks the simulator for LiDAR scans and
builds the observation from leg-tracker tracks, as on the robot
(:mod:`services.evaluator.perception`); results then carry ``tracking_*`` figures.
``true-tracks`` and ``visible-tracks`` are that path's controls: every true
pedestrian, or those the scan sees, in place of the tracker's tracks.
"""
from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from contracts import EvaluationFinished, RunRequest, TransitionBatch, keys
from services.evaluator.policies import make_policy
from services.runtime import ConfigError, Service, opt
from services.report import results_markdown
from services.sim.client import EpisodePlan, RunResult, SimClient, WorldMismatch
from services.sim.world_options import WorldOptions
from splc_domain.control import FEATURES
from splc_domain.crowd.seeds import TEST_SIZE

if TYPE_CHECKING:
    from services.evaluator.perception import TrackedPerception

PERCEPTIONS = ("truth", "tracker", "true-tracks", "visible-tracks")


@dataclasses.dataclass(frozen=True)
class EvaluatorConfig(WorldOptions):
    policy: str = "behaviour"
    """Checkpoint file of a trained policy, or behaviour (noisy ORCA, the dataset's policy) or orca (no noise)."""
    label: str = ""
    """Name of the method in the results (default: the policy's name)."""
    episodes: int = opt(TEST_SIZE, ge=1)
    """Test episodes (seeds 1000 + k; the paper: 500)."""
    seed_plan: str = opt("test", choices=("test", "val", "train", "custom"))
    """Which seeds: test 1000-1499 (default), val 0-99, train 2000+k, custom seed_start+k."""
    seed_start: int = opt(0, ge=0)
    """First seed of a custom plan (e.g. 22000 for the trainer's periodic checks)."""
    worlds: int = opt(100, ge=1, le=4096)
    """Worlds the simulator steps in parallel."""
    out_dir: str = "runs/eval"
    """Where results.json and results.md go."""
    device: str = "cpu"
    """Torch device of a learned policy."""
    start_timeout_s: float = opt(120.0, gt=0)
    """How long to wait for the simulator."""
    exit_when_done: bool = True
    """Exit after writing the results."""
    save_episodes: int = opt(3, ge=0)
    """Keep the transitions of the first K test episodes in out_dir/trajectories (a dataset, for figures)."""
    perception: str = opt("truth", choices=PERCEPTIONS)
    """What the policy sees: truth (the simulator's pedestrians), tracker (leg-tracker tracks from simulated LiDAR, as on
    the robot), or the tracker path's controls: true-tracks (every true pedestrian as a track) and visible-tracks (the true
    pedestrians the scan sees)."""

    def validate(self) -> None:
        super().validate()
        if self.perception != "truth" and self.policy in ("behaviour", "orca"):
            raise ConfigError(f"perception: {self.perception} needs a learned policy (a checkpoint); behaviour and orca "
                              "read the full state")


class EvaluatorService(Service[EvaluatorConfig]):
    """Evaluates one policy on the test cases, many worlds in parallel."""

    kind = "evaluator"
    Config = EvaluatorConfig

    def setup(self) -> None:
        cfg = self.config
        self.world = cfg.crowd_config()
        self.policy = make_policy(cfg.policy, self.world, cfg.device, cfg.profile)
        self.perception: TrackedPerception | None = None
        if cfg.perception != "truth":
            from services.evaluator.perception import TrackedPerception  # scipy, filterpy: only when tracking

            self.perception = TrackedPerception(self.world, self.policy.obs_dim // FEATURES, source=cfg.perception)
        self.sim = SimClient(self.bus, cfg.robot, self.world, run_prefix="eval")
        self.done_pub = self.bus.publisher(EvaluationFinished, keys.stream(cfg.robot, EvaluationFinished.STREAM))

    def run(self) -> None:
        cfg = self.config
        if not self.sim.wait_for_simulator(cfg.start_timeout_s):
            self.message = "no simulator serving requests"
            self.log.error("no simulator subscribed to %s", keys.stream(cfg.robot, RunRequest.STREAM))
            self.stopping.wait()
            return
        try:
            result = self.sim.run(self.policy, EpisodePlan(cfg.seed_plan, cfg.episodes, cfg.seed_start), cfg.worlds,
                                  observe=self.perception.observe if self.perception is not None else None,
                                  lidar=self.perception is not None, keep_episodes=cfg.save_episodes, stopping=self.stopping)
        except WorldMismatch as exc:
            self.message = str(exc)
            self.log.error("%s", exc)
            raise SystemExit(1) from None
        if not result.complete:  # stopped
            return
        self.write_results(result)
        if not cfg.exit_when_done:
            self.stopping.wait()

    def write_results(self, run: RunResult) -> dict[str, float]:
        cfg = self.config
        metrics = run.summary()
        wall = run.wall_s
        label = cfg.label or (self.policy.name if cfg.perception == "truth" else f"{self.policy.name} [{cfg.perception}]")
        result = {"method": label, "policy": cfg.policy, "profile": cfg.profile, "seed_plan": cfg.seed_plan, "perception": cfg.perception,
                  **metrics, **(self.perception.metrics() if self.perception is not None else {}),
                  "eval_wall_s": wall, "eval_episodes_per_s": metrics["episodes"] / wall}
        out = Path(cfg.out_dir)
        out.mkdir(parents=True, exist_ok=True)
        clean = {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in result.items()}
        (out / "results.json").write_text(json.dumps(clean, indent=2, sort_keys=True))  # NaN (no success) -> null
        (out / "results.md").write_text(results_markdown([result]))
        self._save_trajectories(out / "trajectories", run.kept)
        self.done_pub.publish(EvaluationFinished(stamp_ns=time.time_ns(), run_id=run.run_id, method=label,
                                                 metrics={k: float(v) for k, v in result.items()
                                                          if isinstance(v, (int, float)) and np.isfinite(v)}))
        self.message = f"{label}: success {metrics['success']:.1%} on {int(metrics['episodes'])} episodes"
        self.log.info("%s; results in %s", self.message, out)
        return metrics

    def _save_trajectories(self, path: Path, kept: list[TransitionBatch]) -> None:
        """The first test episodes in the dataset format, so ``splc render`` can draw them."""
        if not kept:
            return
        from adapters.dataset_store import rows_of, save
        from splc_domain.dataset import order_and_cut

        k = self.config.save_episodes
        rows: dict[str, list[np.ndarray]] = {}
        for t in kept:
            sel = t.episode < k
            for name, value in rows_of(t).items():
                rows.setdefault(name, []).append(np.asarray(value)[sel])
        arrays = order_and_cut({k2: np.concatenate(v) for k2, v in rows.items()}, None)
        save(path, arrays, {"dt": self.world.dt, "profile": self.config.profile, "policy": self.config.policy,
                            "note": "first test episodes of an evaluation (episode id = test case k, seed 1000 + k)"})

    def detail(self) -> dict[str, float]:
        sim = getattr(self, "sim", None)
        out = {"answered": float(sim.answered if sim else 0), "episodes_traced": float(sim.traced if sim else 0)}
        perception = getattr(self, "perception", None)
        if perception is not None:
            out["tracked_scans"] = float(perception.tally.frames)
        return out



#END
