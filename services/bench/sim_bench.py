"""``splc bench sim``: crowd-world throughput, one world and batched, and a full collection.

Figures (6 pedestrians, numba kernels warmed up first):
- ``steps_per_s_single``: one CrowdWorld, step + observe, fixed action.
- ``steps_per_s_batched``: CrowdBatch of ``batch_size`` worlds, step + observe, resets included.
- ``*_with_policy``: the same with the ORCA behaviour policy choosing the actions.
- ``baseline_orca_step_per_s``: measured in the same run, the public per-call
  ``orca_step`` driven from a Python loop, one world: the cost of not batching.
- ``peer_crowdnav_rvo2_steps_per_s``: the CrowdNav + Python-RVO2 figure quoted in
  the issue for this machine (5,300); quoted, not measured here (RVO2 is not installable).
- with ``--collect N``: ``collect_wall_s`` and ``collect_lost`` of ``splc collect`` through bus and recorder.
"""
from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from adapters.bus import BusConfig
from splc_domain.crowd import BehaviourPolicy, CrowdBatch, CrowdWorld, get_profile, orca_step, train_seed

PEER_QUOTED = 5300.0


def single(profile: str, steps: int, with_policy: bool) -> float:
    cfg = get_profile(profile)
    world = CrowdWorld(cfg, train_seed(0))
    policy = BehaviourPolicy(cfg)
    fixed = np.array([0.0, 1.0]) if cfg.kinematics == "holonomic" else np.array([1.0, 0.0])
    episode = 0
    t0 = time.perf_counter()
    for _ in range(steps):
        result = world.step(policy.act(world.batch)[0] if with_policy else fixed)
        world.observe()
        if result.done:
            episode += 1
            world.reset(train_seed(episode))
    return steps / (time.perf_counter() - t0)


def batched(profile: str, worlds: int, ticks: int, with_policy: bool) -> float:
    cfg = get_profile(profile)
    batch = CrowdBatch(cfg, [train_seed(k) for k in range(worlds)])
    policy = BehaviourPolicy(cfg)
    fixed = np.tile([0.0, 1.0] if cfg.kinematics == "holonomic" else [1.0, 0.0], (worlds, 1))
    nxt = worlds
    t0 = time.perf_counter()
    for _ in range(ticks):
        result = batch.step(policy.act(batch) if with_policy else fixed)
        batch.observe()
        for w in np.flatnonzero(result.done).tolist():
            batch.reset(w, train_seed(nxt))
            nxt += 1
    return worlds * ticks / (time.perf_counter() - t0)


def orca_loop_baseline(steps: int) -> float:
    """Pedestrians only, through the per-call API: what a non-batched design pays."""
    cfg = get_profile("reference")
    world = CrowdWorld(cfg, train_seed(0))
    pos = world.ped_positions.copy()
    vel = np.zeros_like(pos)
    goal = world.ped_goals.copy()
    radii = np.full(len(pos), cfg.ped_radius + cfg.orca_radius_margin)
    vmax = np.full(len(pos), cfg.ped_v_pref)
    t0 = time.perf_counter()
    for _ in range(steps):
        pref = goal - pos
        norm = np.linalg.norm(pref, axis=1, keepdims=True)
        pref = np.where(norm > 1, pref / np.maximum(norm, 1e-12), pref)
        vel = orca_step(pos, vel, pref, radii, vmax, cfg.orca_params)
        pos = pos + vel * cfg.dt
    return steps / (time.perf_counter() - t0)


def run(bus_config: BusConfig, quick: bool = False, batch_size: int = 256, collect: int = 0) -> dict[str, float]:
    """``bus_config``: the bus of the ``collect`` job (the CLI's)."""
    steps = 3000 if quick else 20000
    single("reference", 200, True)  # compile and warm the kernels
    batched("reference", 8, 20, True)
    orca_loop_baseline(50)
    ticks = max(steps // batch_size * 8, 20)
    out: dict[str, float] = {
        "batch_size": batch_size,
        "steps_per_s_single": single("reference", steps, False),
        "steps_per_s_batched": batched("reference", batch_size, ticks, False),
        "steps_per_s_single_with_policy": single("reference", steps, True),
        "steps_per_s_batched_with_policy": batched("reference", batch_size, ticks, True),
        "paper_steps_per_s_batched_with_policy": batched("paper", batch_size, ticks, True),
        "baseline_orca_step_per_s": orca_loop_baseline(steps // 4),
        "peer_crowdnav_rvo2_steps_per_s": PEER_QUOTED,
    }
    out["batched_vs_baseline"] = out["steps_per_s_batched"] / out["baseline_orca_step_per_s"]
    out["single_vs_peer_quoted"] = out["steps_per_s_single"] / PEER_QUOTED
    out["batched_vs_peer_quoted"] = out["steps_per_s_batched"] / PEER_QUOTED
    if collect:
        from services.jobs.collect import collect as run_collect

        with tempfile.TemporaryDirectory() as tmp:
            info = run_collect("reference", collect, Path(tmp), progress=False, bus_config=bus_config)
        out["collect_transitions"] = collect
        out["collect_wall_s"] = info["collect_wall_s"]
        out["collect_lost"] = info["collect_lost"]
    return out
