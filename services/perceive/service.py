"""Adds the leg tracker's view of every transition to a dataset (``splc perceive``; docs/robot.md).

The dataset's episodes are replayed from their seeds and recorded actions, their LiDAR scans rendered
as the lockstep simulator renders them and tracked by the leg tracker (:mod:`services.perceive.replay`).
The output is a dataset directory sharing the input's arrays (hard links) with the view ``tracker``
(``observations_tracker.npy``, ``next_observations_tracker.npy``), which the trainer reads with
``perception = "tracker-replay"``. Outcomes, labels and rewards stay the ground truth's.
"""
from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np

from adapters.dataset_store import is_dataset
from adapters.sim.lidar import LidarConfig
from services.runtime import ConfigError, opt
from services.runtime.job_service import JobConfig, JobService

GOLDEN = (5 ** 0.5 - 1) / 2
MISMATCH = 1e-3
"""Largest difference in an observation feature between a replayed and a recorded state beyond float32 rounding."""
VIEW = "tracker"
"""Name of the observation view this job writes."""


@dataclasses.dataclass(frozen=True)
class PerceiveConfig(JobConfig):
    dataset: str = ""
    """Input dataset directory (collected by ``splc collect`` with the lockstep simulator)."""
    lidar_noise_m: float = opt(LidarConfig.noise_std, ge=0)
    """LiDAR range noise std, m (the simulator's default, which its evaluations with ``--perception tracker`` use)."""
    lidar_dropout: float = opt(LidarConfig.dropout, ge=0, lt=1)
    """Share of beams without a return."""
    degraded_share: float = opt(0.0, ge=0, le=1)
    """Share of the episodes replayed with the degraded LiDAR below instead, spread evenly over the dataset, so that the
    policy learns on both sensors' tracks (0: every episode with the LiDAR above)."""
    degraded_noise_m: float = opt(0.03, ge=0)
    """Range noise std of the degraded LiDAR, m (issue 19's harsher sensor)."""
    degraded_dropout: float = opt(0.1, ge=0, lt=1)
    """Share of the degraded LiDAR's beams without a return."""
    worlds: int = opt(64, ge=1)
    """Episodes replayed side by side per worker."""
    workers: int = opt(2, ge=1, le=64)
    """Processes replaying a share of the episodes each (the tracker is numpy per scan: one core each)."""

    def validate(self) -> None:
        if not self.dataset or not is_dataset(self.dataset):
            raise ConfigError(f"dataset: {self.dataset!r} is not a dataset directory")


def replay_share(dataset: str, episodes: list[int], noise: float, dropout: float, worlds: int) -> dict[str, Any]:
    """One worker's task: the tracker's view of ``episodes`` (indices of the dataset's episode runs) with this LiDAR."""
    from adapters import dataset_store
    from services.perceive.replay import episode_spans, replay_tracker_observations
    from splc_domain.crowd import get_profile
    from splc_domain.episodes import EpisodeScheduler

    data = dataset_store.load(dataset)
    _ids, starts, counts = episode_spans(np.asarray(data.arrays["episode"]))
    seed_of = EpisodeScheduler("train").seed_of  # the collection's seed plan
    r = replay_tracker_observations(get_profile(data.world), data.arrays, seed_of,
                                    LidarConfig(noise_std=noise, dropout=dropout), worlds=worlds, episodes=episodes)
    rows = np.concatenate([np.arange(starts[k], starts[k] + counts[k]) for k in episodes]) if episodes else np.zeros(0, int)
    return {"rows": rows, "observations": r.observations[rows], "next_observations": r.next_observations[rows],
            "metrics": r.metrics}


def degraded_episodes(count: int, share: float) -> np.ndarray:
    """(count,) bool: the episodes replayed with the degraded LiDAR, ``share`` of them spread evenly over the dataset
    (a golden-ratio sequence: any stretch of episodes holds about that share)."""
    return (np.arange(count) * GOLDEN % 1.0) < share


class PerceiveService(JobService):
    """Gives a dataset the leg tracker's view of its transitions."""

    kind = "perceive"
    Config = PerceiveConfig
    artifact_kind = "observation_view"

    def work(self) -> tuple[dict[str, str], dict[str, float]]:
        from adapters import dataset_store

        cfg: PerceiveConfig = self.config  # type: ignore[assignment]
        out = dataset_store.linked_copy(cfg.dataset, cfg.out_dir)
        data = dataset_store.load(out)
        obs = np.zeros(data.arrays["observations"].shape, dtype=np.float32)
        nxt = np.zeros_like(obs)
        from services.perceive.replay import episode_spans

        count = episode_spans(np.asarray(data.arrays["episode"]))[0].size
        degraded = degraded_episodes(count, cfg.degraded_share)
        args = []
        for sensor, noise, dropout in ((False, cfg.lidar_noise_m, cfg.lidar_dropout),
                                       (True, cfg.degraded_noise_m, cfg.degraded_dropout)):
            episodes = np.flatnonzero(degraded == sensor)
            args += [(str(out), part.tolist(), noise, dropout, cfg.worlds)
                     for part in np.array_split(episodes, cfg.workers) if part.size]
        t0 = time.perf_counter()
        if cfg.workers == 1:
            parts = [replay_share(*a) for a in args]
        else:
            import multiprocessing

            # spawn: a fresh interpreter per worker, not a fork of a process that holds the bus's threads
            with multiprocessing.get_context("spawn").Pool(cfg.workers) as pool:
                parts = pool.starmap(replay_share, args)
        for p in parts:
            obs[p["rows"]], nxt[p["rows"]] = p["observations"], p["next_observations"]
        metrics = _combined([p["metrics"] for p in parts], time.perf_counter() - t0)
        if metrics["replay_rows"] != data.transitions:
            raise RuntimeError(f"replayed {metrics['replay_rows']:.0f} of {data.transitions} transitions")
        if metrics["replay_median_obs_error"] > MISMATCH:
            raise RuntimeError(f"dataset: the replayed episodes do not match the recorded ones (median largest difference "
                               f"{metrics['replay_median_obs_error']:.3g} in an observation feature): not collected by "
                               "`splc collect` in its world with the train seed plan?")
        info = {"source": "leg tracker on replayed LiDAR scans", "lidar_noise_m": cfg.lidar_noise_m,
                "lidar_dropout": cfg.lidar_dropout, "degraded_share": cfg.degraded_share,
                "degraded_episodes": int(degraded.sum()), **{k: v for k, v in metrics.items() if k.startswith("replay_")}}
        dataset_store.add_observation_view(out, VIEW, obs, nxt, info)
        if metrics["replay_max_obs_error"] > MISMATCH:
            self.log.warning("replayed states differ from the recorded ones by up to %.3g in an observation feature "
                             "(float32 actions; %d episodes end otherwise)", metrics["replay_max_obs_error"],
                             metrics["replay_outcome_differs"])
        return {"dataset": str(out), "observations": str(out / f"observations_{VIEW}.npy")}, metrics


def _combined(parts: list[dict[str, Any]], wall_s: float) -> dict[str, float]:
    """The tasks' figures as one run's of ``wall_s``: sums of counts, row-weighted means of rates, the largest error."""
    rows = np.array([p["replay_rows"] for p in parts], dtype=float)
    weight = rows / max(rows.sum(), 1.0)
    out: dict[str, float] = {}
    for key in ("replay_rows", "replay_episodes", "replay_outcome_differs", "tracking_scans"):
        out[key] = float(sum(p[key] for p in parts))
    out["replay_max_obs_error"] = float(max(p["replay_max_obs_error"] for p in parts))
    out["replay_median_obs_error"] = float(np.median(np.concatenate([p["episode_obs_error"] for p in parts])))
    out["replay_s"] = wall_s
    out["replay_rows_per_s"] = out["replay_rows"] / max(out["replay_s"], 1e-9)
    for key in ("tracking_recall_3m", "tracking_mota", "tracking_position_rmse_m", "tracking_velocity_rmse_mps",
                "tracking_false_positives_per_step", "tracking_padded_peds_per_step", "tracking_obs_mae"):
        values = np.array([p[key] for p in parts], dtype=float)
        out[key] = float(np.nansum(values * weight))
    return out
