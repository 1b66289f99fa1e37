"""The leg tracker's view of every recorded transition, by replaying the dataset's episodes.

Every episode is a pure function of its seed and the robot's actions (:class:`CrowdBatch`), and the
lockstep simulator's scans of an episode are a pure function of its seed and states
(:class:`adapters.sim.world_scans.WorldScanner`). So the episodes of a dataset can be run again from
their seeds with their recorded actions, their scans rendered as a lockstep run with LiDAR renders
them, and the scans fed to one :class:`~splc_domain.tracking.LegTracker` per episode through the
evaluator's :class:`services.evaluator.perception.TrackedPerception`: the observation the policy would
have read on the robot at every recorded step, lag, occlusion, confirmation delay and spurious tracks
included, which an augmentation of the true observations can only approximate.

The recorded actions are float32 copies of the float64 actions the simulator executed, so a replayed
state differs from the recorded one by float32 rounding, compounding over an episode (pedestrians who see
the robot react to the difference). The replay measures it against the recorded observations: the
largest absolute difference per episode, and the episodes whose outcome came out otherwise; those keep
their replayed (tracker) rows, which are still what the tracker sees of a state that near.
"""
from __future__ import annotations

import dataclasses
import time
from typing import Any, Callable, Sequence

import numpy as np

from adapters.sim.lidar import LidarConfig
from adapters.sim.world_scans import WorldScanner
from contracts import WorldsState
from services.evaluator.perception import TrackedPerception
from splc_domain.crowd import CrowdBatch, CrowdConfig
from splc_domain.dataset import OUTCOME_RUNNING


@dataclasses.dataclass
class ReplayResult:
    """Tracker observations aligned with the dataset's rows, and how closely the replay matched the recording."""

    observations: np.ndarray
    next_observations: np.ndarray
    max_obs_error: np.ndarray
    """(E,) per replayed episode, the largest absolute difference between replayed and recorded true observations."""
    outcome_differs: int
    metrics: dict[str, Any]


def episode_spans(episode: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ids, first row, row count) of each run of equal ``episode`` values (the dataset is in episode order)."""
    starts = np.flatnonzero(np.r_[True, episode[1:] != episode[:-1]])
    counts = np.diff(np.r_[starts, episode.size])
    return episode[starts], starts, counts


def replay_tracker_observations(world: CrowdConfig, arrays: dict[str, np.ndarray], seed_of: Callable[[int], int],
                                lidar: LidarConfig,
                                worlds: int = 64, episodes: Sequence[int] | None = None,
                                source: str = "tracker") -> ReplayResult:
    """The tracker's observations of the rows of ``episodes`` (indices into the dataset's episode runs; default all).

    ``seed_of(episode_id)`` gives each episode's seed (the collection's seed plan); ``lidar`` is the sensor the
    lockstep simulator renders; ``source``: where the tracks come from
    (:data:`services.evaluator.perception.TRACK_SOURCES`; ``true-tracks`` gives back the recorded observations, the
    replay's control). Rows of episodes not replayed are left zero."""
    ep_ids, starts, counts = episode_spans(np.asarray(arrays["episode"]))
    order = np.arange(ep_ids.size) if episodes is None else np.asarray(episodes, dtype=np.int64)
    recorded_obs, actions = arrays["observations"], np.asarray(arrays["actions"], dtype=np.float64)
    outcome = np.asarray(arrays["outcome"])
    obs_out = np.zeros(recorded_obs.shape, dtype=np.float32)
    next_out = np.zeros(recorded_obs.shape, dtype=np.float32)
    max_err = np.zeros(order.size)
    slots = min(worlds, max(order.size, 1))
    batch = CrowdBatch(world, [0] * slots)
    scanner = WorldScanner(slots, world.num_peds, lidar)
    perception = TrackedPerception(world, world.num_peds, source=source)
    slot_job = np.full(slots, -1, dtype=np.int64)  # index into ``order`` of the episode each slot replays
    slot_step = np.zeros(slots, dtype=np.int64)
    pending = iter(range(order.size))
    differs = 0
    tick = 0
    t0 = time.perf_counter()

    def start(slot: int) -> None:
        job = next(pending, -1)
        slot_job[slot] = job
        if job < 0:
            return
        k = int(order[job])
        batch.reset(slot, int(seed_of(int(ep_ids[k]))))
        scanner.reset(slot, int(seed_of(int(ep_ids[k]))), batch.ped_velocities[slot])
        slot_step[slot] = 0

    def tracked(rows: np.ndarray, steps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The tracker's and the true observations of the worlds ``rows`` in their present states."""
        pose = np.column_stack([batch.robot_position[rows], batch.robot_theta[rows]])
        truth = batch.observe()[rows]
        state = WorldsState(
            tick=tick, stamp_ns=0, config_id="replay", slots=rows.astype(np.int32), episode=slot_job[rows],
            seed=batch.seeds[rows], step=steps.astype(np.int32), reset_draws=batch.reset_draws[rows],
            time_s=batch.global_time[rows], robot_pos=batch.robot_position[rows], robot_vel=batch.robot_velocity[rows],
            robot_theta=batch.robot_theta[rows], robot_goal=batch.robot_goal[rows], ped_pos=batch.ped_positions[rows],
            ped_vel=batch.ped_velocities[rows], ped_goal=batch.ped_goals[rows], obs=truth,
            scans=scanner.render(rows, pose, batch.ped_positions[rows], batch.ped_velocities[rows]),
            scan_angle_min=lidar.angle_min, scan_angle_increment=lidar.angle_increment,
            scan_range_min=lidar.range_min, scan_range_max=lidar.range_max)
        return perception.observe(state), truth

    for slot in range(slots):
        start(slot)
    current = np.zeros((slots, recorded_obs.shape[1]), dtype=np.float32)
    live = np.flatnonzero(slot_job >= 0)
    if live.size:
        current[live], truth = tracked(live, slot_step[live])
        _check(live, truth, slot_job, slot_step, order, starts, recorded_obs, max_err)
    while (slot_job >= 0).any():
        rows = np.flatnonzero(slot_job >= 0)
        act = np.zeros((slots, 2))
        idx = starts[order[slot_job[rows]]] + slot_step[rows]
        act[rows] = actions[idx]
        obs_out[idx] = current[rows]
        res = batch.step(act)
        scanner.advance(batch.ped_velocities, world.dt)
        tick += 1
        slot_step[rows] += 1
        nxt, truth_next = tracked(rows, slot_step[rows])
        next_out[idx] = nxt
        current[rows] = nxt
        last = slot_step[rows] >= counts[order[slot_job[rows]]]
        for j, slot in enumerate(rows):
            if not last[j]:
                continue
            k = int(order[slot_job[slot]])
            end = starts[k] + counts[k] - 1
            if outcome[end] != OUTCOME_RUNNING and int(res.outcome[slot]) != int(outcome[end]):
                differs += 1
            start(int(slot))
        fresh = rows[last]
        fresh = fresh[slot_job[fresh] >= 0]
        if fresh.size:
            current[fresh], truth = tracked(fresh, slot_step[fresh])
        going = rows[~last]
        if going.size:
            _check(going, truth_next[~last], slot_job, slot_step, order, starts, recorded_obs, max_err)
        if fresh.size:
            _check(fresh, truth, slot_job, slot_step, order, starts, recorded_obs, max_err)
    wall = time.perf_counter() - t0
    rows_done = int(counts[order].sum()) if order.size else 0
    metrics = {**perception.metrics(), "replay_rows": float(rows_done), "replay_episodes": float(order.size),
               "replay_s": wall, "replay_rows_per_s": rows_done / max(wall, 1e-9),
               "replay_max_obs_error": float(max_err.max()) if max_err.size else 0.0, "episode_obs_error": max_err,
               "replay_outcome_differs": float(differs)}
    return ReplayResult(obs_out, next_out, max_err, differs, metrics)


def _check(rows: np.ndarray, truth: np.ndarray, slot_job: np.ndarray, slot_step: np.ndarray, order: np.ndarray,
           starts: np.ndarray, recorded: np.ndarray, max_err: np.ndarray) -> None:
    """Largest difference between the replayed true observations and the recorded ones, per episode."""
    idx = starts[order[slot_job[rows]]] + slot_step[rows]
    err = np.abs(truth - recorded[idx]).max(axis=1)
    np.maximum.at(max_err, slot_job[rows], err)
