"""Runs a policy on the fixed test cases (seeds 1000-1499) through a simulator serving requests.

The evaluator sends a RunRequest, answers every WorldsState of that run with
its policy's actions, follows the TransitionBatch stream to trace every
episode, and when RunFinished arrives writes results.json and results.md and
publishes EvaluationFinished.

``perception``: ``truth`` (default) feeds the policy the simulator's observation
of the true pedestrians; ``tracker`` asks the simulator for LiDAR scans and
builds the observation from leg-tracker tracks, as on the robot
(:mod:`services.evaluator.perception`); results then carry ``tracking_*`` figures.
"""
from __future__ import annotations

import dataclasses
import json
import queue
import time
import uuid
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from adapters.bus import Received
from contracts import (ActionBatch, EvaluationFinished, RunFinished, RunRequest, TransitionBatch, WorldsState, keys)
from services.evaluator.policies import ObservationPolicy, make_policy
from services.runtime import ConfigError, Service, opt
from services.report import results_markdown
from services.sim.world_options import WorldOptions, config_id
from splc_domain.evaluation import EpisodeTrace, summarize

if TYPE_CHECKING:
    from services.evaluator.perception import TrackedPerception


@dataclasses.dataclass(frozen=True)
class EvaluatorConfig(WorldOptions):
    policy: str = "behaviour"
    """Checkpoint file of a trained policy, or behaviour (noisy ORCA, the dataset's policy) or orca (no noise)."""
    label: str = ""
    """Name of the method in the results (default: the policy's name)."""
    episodes: int = opt(500, ge=1)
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
    perception: str = opt("truth", choices=("truth", "tracker"))
    """What the policy sees: truth (the simulator's pedestrians) or tracker (leg-tracker tracks from simulated LiDAR, as on the robot)."""

    def validate(self) -> None:
        super().validate()
        if self.perception == "tracker" and self.policy in ("behaviour", "orca"):
            raise ConfigError("perception: tracker needs a learned policy (a checkpoint); behaviour and orca read the full state")


class EvaluatorService(Service[EvaluatorConfig]):
    """Evaluates one policy on the test cases, many worlds in parallel."""

    kind = "evaluator"
    Config = EvaluatorConfig

    def setup(self) -> None:
        cfg = self.config
        self.world = cfg.crowd_config()
        self.expected_id = config_id(self.world)
        self.policy = make_policy(cfg.policy, self.world, cfg.device)
        self.perception: TrackedPerception | None = None
        if cfg.perception == "tracker":
            from services.evaluator.perception import TrackedPerception  # scipy, filterpy: only when tracking

            assert isinstance(self.policy, ObservationPolicy)
            self.perception = TrackedPerception(self.world, self.policy.num_peds)
        self._last_answer: ActionBatch | None = None
        self.run_id = f"eval-{uuid.uuid4().hex[:8]}"
        self.traces: dict[int, EpisodeTrace] = {}
        self.kept: list[TransitionBatch] = []
        self.answered = 0
        self.finished: queue.SimpleQueue[RunFinished] = queue.SimpleQueue()
        r = cfg.robot
        self.action_pub = self.bus.publisher(ActionBatch, keys.stream(r, ActionBatch.STREAM))
        self.request_pub = self.bus.publisher(RunRequest, keys.stream(r, RunRequest.STREAM))
        self.done_pub = self.bus.publisher(EvaluationFinished, keys.stream(r, EvaluationFinished.STREAM))
        self.bus.subscribe(WorldsState, keys.stream(r, WorldsState.STREAM), self._on_state)
        self.bus.subscribe(TransitionBatch, keys.stream(r, TransitionBatch.STREAM), self._on_transitions)
        self.bus.subscribe(RunFinished, keys.stream(r, RunFinished.STREAM), self._on_finished)

    def _on_state(self, r: Received[WorldsState]) -> None:
        s = r.msg
        if s.config_id != self.expected_id:
            self.bus.ratelog.warning("config", "world %s is not the evaluator's %s", s.config_id, self.expected_id)
            return
        last = self._last_answer
        if last is not None and last.tick == s.tick and np.array_equal(last.slots, s.slots):
            self.action_pub.publish(last)  # the simulator republished a state: same answer, trackers not fed twice
            return
        if self.perception is not None:
            assert isinstance(self.policy, ObservationPolicy)
            actions = self.policy.act(self.perception.observe(s), s)
        else:
            actions = self.policy.answer(s)
        self._last_answer = ActionBatch(tick=s.tick, stamp_ns=time.time_ns(), slots=s.slots, actions=actions, source=self.policy.name)
        self.action_pub.publish(self._last_answer)
        self.answered += 1

    def _on_transitions(self, r: Received[TransitionBatch]) -> None:
        t = r.msg
        if (t.episode < self.config.save_episodes).any():
            self.kept.append(t)
        for i, ep in enumerate(t.episode.tolist()):
            trace = self.traces.setdefault(ep, EpisodeTrace(seed=ep))
            trace.add_step(t.robot_pos[i], t.next_robot_pos[i], float(t.dmin[i]), bool(t.danger[i]), float(t.reward[i]), int(t.outcome[i]))

    def _on_finished(self, r: Received[RunFinished]) -> None:
        if r.msg.run_id == self.run_id:
            self.finished.put(r.msg)

    def run(self) -> None:
        cfg = self.config
        if not self.request_pub.wait_for_subscribers(cfg.start_timeout_s):
            self.message = "no simulator serving requests"
            self.log.error("no simulator subscribed to %s", keys.stream(cfg.robot, RunRequest.STREAM))
            self.stopping.wait()
            return
        t0 = time.perf_counter()
        self.request_pub.publish(RunRequest(stamp_ns=time.time_ns(), run_id=self.run_id, seed_plan=cfg.seed_plan,
                                            seed_start=cfg.seed_start, episodes=cfg.episodes, worlds=cfg.worlds,
                                            lidar=self.perception is not None))
        while not self.stopping.is_set():
            try:
                self.finished.get(timeout=0.2)
                break
            except queue.Empty:
                continue
        else:
            return
        time.sleep(0.2)  # the last TransitionBatch is published before RunFinished; let it be handled
        wall = time.perf_counter() - t0
        self.write_results(wall)
        if not cfg.exit_when_done:
            self.stopping.wait()

    def write_results(self, wall: float) -> dict[str, float]:
        cfg = self.config
        metrics = summarize(list(self.traces.values()), self.world.dt)
        label = cfg.label or (self.policy.name if cfg.perception == "truth" else f"{self.policy.name} [{cfg.perception}]")
        result = {"method": label, "policy": cfg.policy, "profile": cfg.profile, "seed_plan": cfg.seed_plan, "perception": cfg.perception,
                  **metrics, **(self.perception.metrics() if self.perception is not None else {}),
                  "eval_wall_s": wall, "eval_episodes_per_s": metrics["episodes"] / wall}
        out = Path(cfg.out_dir)
        out.mkdir(parents=True, exist_ok=True)
        clean = {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in result.items()}
        (out / "results.json").write_text(json.dumps(clean, indent=2, sort_keys=True))  # NaN (no success) -> null
        (out / "results.md").write_text(results_markdown([result]))
        self._save_trajectories(out / "trajectories")
        self.done_pub.publish(EvaluationFinished(stamp_ns=time.time_ns(), run_id=self.run_id, method=label,
                                                 metrics={k: float(v) for k, v in result.items()
                                                          if isinstance(v, (int, float)) and np.isfinite(v)}))
        self.message = f"{label}: success {metrics['success']:.1%} on {int(metrics['episodes'])} episodes"
        self.log.info("%s; results in %s", self.message, out)
        return metrics

    def _save_trajectories(self, path: Path) -> None:
        """The first test episodes in the dataset format, so ``splc render`` can draw them."""
        if not self.kept:
            return
        from adapters.dataset_store import rows_of, save
        from splc_domain.dataset import order_and_cut

        k = self.config.save_episodes
        rows: dict[str, list[np.ndarray]] = {}
        for t in self.kept:
            sel = t.episode < k
            for name, value in rows_of(t).items():
                rows.setdefault(name, []).append(np.asarray(value)[sel])
        arrays = order_and_cut({k2: np.concatenate(v) for k2, v in rows.items()}, None)
        save(path, arrays, {"dt": self.world.dt, "profile": self.config.profile, "policy": self.config.policy,
                            "note": "first test episodes of an evaluation (episode id = test case k, seed 1000 + k)"})

    def detail(self) -> dict[str, float]:
        out = {"answered": float(getattr(self, "answered", 0)), "episodes_traced": float(len(getattr(self, "traces", {})))}
        perception = getattr(self, "perception", None)
        if perception is not None:
            out["tracked_scans"] = float(perception.tally.frames)
        return out



#END
