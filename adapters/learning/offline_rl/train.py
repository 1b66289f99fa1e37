"""The offline training loop shared by the three algorithms.

``train`` builds the agent and a replay buffer from the dataset arrays,
runs ``steps`` updates, averages the losses over ``log_every`` updates into
the history, and calls ``evaluate(policy, step)`` every ``eval_every`` updates
(and after the last). With the same config (seed included) on CPU, two runs
give bit-identical parameters, and so does a run stopped and continued from a
resume point (``train(..., resume=ResumeFile(...))``, ``offline_rl.resume``).
"""
from __future__ import annotations

import copy
import dataclasses
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import torch

from adapters.learning.offline_rl.agent import OfflineAgent, set_seed
from adapters.learning.offline_rl.augment import TrackerAugment
from adapters.learning.offline_rl.config import CONFIGS, OfflineRLConfig
from adapters.learning.offline_rl.policy import AgentPolicy
from adapters.learning.offline_rl.registry import make_agent, make_buffer, make_config
from adapters.learning.offline_rl.resume import ResumeFile, ResumePoint
from adapters.learning.stop import TrainingStopped
from splc_domain.control import Policy

History = dict[str, list[dict[str, Any]]]


class BestPolicy:
    """The agent's state at its best periodic evaluation, for choosing the checkpoint to keep.

    Best = highest success, then fewer collisions; on a tie the later step wins (more training,
    a smaller learning rate). Closed-loop success swings by tens of points between nearby
    checkpoints (docs/experiments.md, "What the policy needed"), so the last state is a noisy pick. Choose on
    episodes that are not the test cases: the trainer's periodic evaluation uses seeds 22000+.
    """

    def __init__(self) -> None:
        self.step: int | None = None
        self.record: dict[str, Any] = {}
        self.state: dict[str, Any] | None = None
        self._key: tuple[float, float] | None = None

    def offer(self, step: int, record: Mapping[str, Any], agent: OfflineAgent) -> bool:
        """Keep a copy of ``agent``'s state if ``record`` (an evaluation) is the best so far; True if kept."""
        if "success" not in record:  # a skipped evaluation (no simulator answered)
            return False
        key = (float(record["success"]), -float(record.get("collision", 0.0)))
        if self._key is not None and key < self._key:
            return False
        self._key, self.step, self.record = key, step, dict(record)
        self.state = copy.deepcopy(agent.state_dict())
        return True

    def to_dict(self) -> dict[str, Any]:
        """Plain data for a resume point."""
        return {"step": self.step, "record": self.record, "state": self.state,
                "key": None if self._key is None else list(self._key)}

    def restore(self, d: Mapping[str, Any]) -> None:
        self.step, self.record, self.state = d["step"], dict(d["record"]), d["state"]
        self._key = None if d["key"] is None else (float(d["key"][0]), float(d["key"][1]))


def q_value_bound(rewards: np.ndarray, cfg: OfflineRLConfig) -> float:
    """The largest |Q| any policy can have on these rewards: max |scale r + bias| / (1 - gamma), the rewards as the
    update sees them. A critic's mean Q beyond it is extrapolating, not estimating (a diverging critic)."""
    r = np.asarray(rewards, dtype=np.float64) * cfg.reward_scale + cfg.reward_bias
    return float(np.abs(r).max(initial=0.0)) / (1.0 - cfg.gamma)


def _mean_logs(logs: list[dict[str, float]]) -> dict[str, float]:
    keys: dict[str, list[float]] = {}
    for d in logs:
        for k, v in d.items():
            keys.setdefault(k, []).append(v)
    return {k: float(np.mean(v)) for k, v in keys.items()}


def train(algo: str, arrays: Mapping[str, np.ndarray], rewards: np.ndarray, cfg: OfflineRLConfig | None = None,
          steps: int | None = None, progress: Callable[[int, dict[str, Any]], None] | None = None,
          evaluate: Callable[[Policy, int], dict[str, Any]] | None = None, eval_every: int = 500,
          log_every: int = 100, best: BestPolicy | None = None,
          should_stop: Callable[[], bool] | None = None,
          resume: ResumeFile | None = None) -> tuple[OfflineAgent, History]:
    """Train ``algo`` ("iql" | "cql" | "td3bc") offline on ``arrays`` with per-transition ``rewards``.

    arrays: the dataset's arrays (``adapters.dataset_store.Dataset.arrays``): observations, next_observations, actions,
            terminals and timeouts are read.
    rewards: (N,) the reward column to learn from (env reward, HR relabel, learned reward, ...).
    cfg: the algorithm's config; None gives the defaults. ``steps`` (default cfg.max_steps)
         replaces cfg.max_steps so the cosine schedules span the run actually made.
    progress(step, record): called with each history record (train averages and evaluations).
    evaluate(policy, step): ``policy`` is the deterministic actor behind the policy port
            (:class:`~adapters.learning.offline_rl.policy.AgentPolicy`: world-frame actions in the robot's
            bounds); its returned dict is stored in the history under "eval".
    best: offered every evaluation; afterwards it holds the state of the best one (the returned agent
          is always the last state).
    should_stop: asked before every step; yes raises ``TrainingStopped`` (a service shutting down): at once
            without ``resume``, else after the next log step, whose resume point it writes first.
    resume: where to keep resume points: written at the first log step ``resume.every`` steps after
            the last one (after that step's evaluation) and at the end. If the file holds a point of
            this config and data, training continues after its step (``resume.resumed_from``).
    Returns the agent and {"train": [{step, time_s, steps_per_s, <loss means>}], "eval": [{step, ...}]}. A train record
    whose mean Q lies beyond ``q_value_bound`` carries that bound as ``q_over_bound``.
    """
    cfg = cfg if cfg is not None else make_config(algo)
    if not isinstance(cfg, CONFIGS[algo]):
        raise TypeError(f"{algo} needs a {CONFIGS[algo].__name__}, got {type(cfg).__name__}")
    steps = int(cfg.max_steps if steps is None else steps)
    if steps != cfg.max_steps:
        cfg = dataclasses.replace(cfg, max_steps=steps)
    set_seed(cfg.seed)
    obs = arrays["observations"]
    if obs.shape[1] != cfg.obs_dim:
        raise ValueError(f"dataset observations have {obs.shape[1]} features, config says {cfg.obs_dim}")

    agent = make_agent(algo, cfg)
    bound = q_value_bound(rewards, cfg)
    if cfg.normalize_obs:
        agent.set_obs_stats(obs)
    buffer = make_buffer(arrays, rewards, cfg)
    # Its own stream (seed + 3), apart from the init (seed), the agent (seed + 1) and the buffer (seed + 2).
    augment = TrackerAugment(cfg.seed + 3, cfg.device, cfg.privileged_critic, cfg.sensor_degradation,
                             cfg.track_noise_scale) \
        if cfg.perception == "tracker" else None
    history: History = {"train": [], "eval": []}

    def run_eval(step: int) -> None:
        if evaluate is None:
            return
        record = {"step": step, **evaluate(AgentPolicy(agent, f"{algo} step {step}"), step)}
        history["eval"].append(record)
        if best is not None:
            best.offer(step, record, agent)
        if progress is not None:
            progress(step, {"eval": record})

    first, time_before = 1, 0.0
    point = resume.load() if resume is not None else None
    if point is not None:
        agent.load_state_dict(point.agent)
        buffer.generator.set_state(point.buffer_generator)
        torch.set_rng_state(point.torch_rng)
        if augment is not None and point.augment_generator is not None:
            augment.generator.set_state(point.augment_generator)
        history = point.history
        if best is not None and point.best is not None:
            best.restore(point.best)
        first, time_before = point.step + 1, point.time_s
    last_saved = first - 1

    window: list[dict[str, float]] = []
    t0 = t_window = time.perf_counter()
    stop_asked = False
    for step in range(first, steps + 1):
        if not stop_asked and should_stop is not None and should_stop():
            if resume is None:
                raise TrainingStopped(f"stopped before step {step} of {steps}")
            # on to the next log step (at most log_every - 1 steps, and its evaluation if one is due): its resume
            # point keeps the run's records whole, and a stop loses nothing instead of up to resume.every steps
            stop_asked = True
        batch = buffer.sample(cfg.batch_size)
        window.append(agent.update(augment(batch) if augment is not None else batch))
        logged = step % log_every == 0 or step == steps
        if logged:
            now = time.perf_counter()
            record = {"step": step, "time_s": time_before + now - t0,
                      "steps_per_s": len(window) / max(now - t_window, 1e-9), **_mean_logs(window)}
            if abs(record.get(agent.q_stat, 0.0)) > bound:  # a diverging critic: say so where the numbers are
                record["q_over_bound"] = bound
            history["train"].append(record)
            window, t_window = [], now
            if progress is not None:
                progress(step, record)
        if eval_every and (step % eval_every == 0 or step == steps):
            run_eval(step)
        if resume is not None and logged and (step - last_saved >= resume.every or step == steps or stop_asked):
            resume.save(ResumePoint(step=step, time_s=time_before + time.perf_counter() - t0, agent=agent.state_dict(),
                                    buffer_generator=buffer.generator.get_state(), torch_rng=torch.get_rng_state(),
                                    history=history, best=best.to_dict() if best is not None else None,
                                    augment_generator=augment.generator.get_state() if augment is not None else None))
            last_saved = step
        if stop_asked and logged and step < steps:
            raise TrainingStopped(f"stopped after step {step} of {steps} (its resume point saved)")
    return agent, history
