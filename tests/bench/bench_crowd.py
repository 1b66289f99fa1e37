"""Throughput of the crowd world: single-world and batched steps per second.

Run as a script: ``python tests/bench/bench_crowd.py [--profile reference]``.
Not a test (pytest does not collect ``bench_*.py``). Numba compilation is
excluded by a warm-up run.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from splc_domain.crowd import BehaviourPolicy, CrowdBatch, CrowdWorld, get_profile, train_seed


def bench_single(profile: str, steps: int, with_policy: bool) -> float:
    cfg = get_profile(profile)
    world = CrowdWorld(cfg, train_seed(0))
    policy = BehaviourPolicy(cfg)
    fixed = np.array([0.0, 1.0]) if cfg.kinematics == "holonomic" else np.array([1.0, 0.0])
    episode = 0
    t0 = time.perf_counter()
    for _ in range(steps):
        action = policy.act(world.batch)[0] if with_policy else fixed
        result = world.step(action)
        world.observe()
        if result.done:
            episode += 1
            world.reset(train_seed(episode))
    return steps / (time.perf_counter() - t0)


def bench_batch(profile: str, num_worlds: int, batch_steps: int, with_policy: bool) -> float:
    cfg = get_profile(profile)
    batch = CrowdBatch(cfg, [train_seed(k) for k in range(num_worlds)])
    policy = BehaviourPolicy(cfg)
    next_seed = num_worlds
    fixed = np.tile([0.0, 1.0] if cfg.kinematics == "holonomic" else [1.0, 0.0], (num_worlds, 1))
    t0 = time.perf_counter()
    for _ in range(batch_steps):
        actions = policy.act(batch) if with_policy else fixed
        result = batch.step(actions)
        batch.observe()
        for w in np.flatnonzero(result.done).tolist():
            batch.reset(w, train_seed(next_seed))
            next_seed += 1
    return num_worlds * batch_steps / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--profile", default="reference")
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--worlds", type=int, default=256)
    args = parser.parse_args()
    bench_single(args.profile, 200, True)  # compile / warm caches
    bench_batch(args.profile, 8, 20, True)
    for with_policy in (False, True):
        tag = "step+observe+behaviour policy" if with_policy else "step+observe"
        s = bench_single(args.profile, args.steps, with_policy)
        b = bench_batch(args.profile, args.worlds, max(args.steps // args.worlds * 8, 50), with_policy)
        print(f"[{args.profile}] {tag:30s} single: {s:10,.0f} steps/s   "
              f"batched (B={args.worlds}, resets included): {b:10,.0f} env steps/s")


if __name__ == "__main__":
    main()
