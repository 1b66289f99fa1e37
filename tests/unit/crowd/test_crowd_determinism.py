"""Episodes are pure functions of their seed, and reproduce the reference."""

from __future__ import annotations

import hashlib
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from splc_domain.crowd import BehaviourPolicy, CrowdBatch, CrowdWorld, Outcome, get_profile
from splc_domain.crowd.scenario import episode_rng, sample_circle_crossing

pytestmark = pytest.mark.unit

DATA = Path(__file__).parent / "data"
REPO = Path(__file__).resolve().parents[3]


def episode_hash(profile: str, seed: int) -> str:
    """SHA-256 over every state array, observation and reward of one episode."""
    cfg = get_profile(profile)
    world = CrowdWorld(cfg, seed)
    policy = BehaviourPolicy(cfg)
    h = hashlib.sha256()
    for _ in range(cfg.max_episode_steps):
        h.update(world.observe().tobytes())
        r = world.step(policy.act(world.batch)[0])
        for a in (world.robot_position, world.robot_velocity, world.ped_positions,
                  world.ped_velocities, world.ped_goals):
            h.update(a.tobytes())
        h.update(np.array([r.reward, r.dmin, int(r.outcome), world.robot_theta]).tobytes())
        if r.done:
            break
    return h.hexdigest()


@pytest.mark.parametrize("profile", ["reference", "paper"])
def test_same_seed_same_episode_bit_for_bit(profile: str) -> None:
    assert episode_hash(profile, 1000) == episode_hash(profile, 1000)
    assert episode_hash(profile, 1000) != episode_hash(profile, 1001)


def test_same_hash_in_a_fresh_process() -> None:
    code = ("import sys; sys.path.insert(0, {tests!r}); sys.path.insert(0, {repo!r});"
            "from test_crowd_determinism import episode_hash;"
            "print(episode_hash('paper', 1234), episode_hash('reference', 7))").format(
        tests=str(Path(__file__).parent), repo=str(REPO))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=300, cwd=REPO)
    assert out.stdout.split() == [episode_hash("paper", 1234), episode_hash("reference", 7)]


def test_batched_worlds_equal_single_worlds() -> None:
    cfg = get_profile("paper")
    seeds = [3, 1000, 2024, 99]
    batch = CrowdBatch(cfg, seeds)
    bpol = BehaviourPolicy(cfg)
    singles = [CrowdWorld(cfg, s) for s in seeds]
    spols = [BehaviourPolicy(cfg) for _ in seeds]
    live = np.ones(len(seeds), dtype=bool)
    for _ in range(cfg.max_episode_steps):
        res = batch.step(bpol.act(batch))
        obs = batch.observe()
        for k, (w, p) in enumerate(zip(singles, spols, strict=True)):
            if not live[k]:
                continue
            r = w.step(p.act(w.batch)[0])
            assert r.reward == res.reward[k] and r.outcome == res.outcome[k]
            np.testing.assert_array_equal(w.ped_positions, batch.ped_positions[k])
            np.testing.assert_array_equal(w.observe(), obs[k])
            live[k] = not r.done
        if not live.any():
            break


def reference_starts(seed: int) -> np.ndarray:
    """CrowdNav's generate_circle_crossing_human, restated with np.random.seed semantics."""
    rs = np.random.RandomState(seed)
    agents = [((0.0, -4.0), (0.0, 4.0))]
    for _ in range(6):
        while True:
            angle = rs.random_sample() * np.pi * 2
            px = 4 * np.cos(angle) + (rs.random_sample() - 0.5)
            py = 4 * np.sin(angle) + (rs.random_sample() - 0.5)
            if all(math.dist((px, py), p) >= 0.8 and math.dist((px, py), g) >= 0.8 for p, g in agents):
                break
        agents.append(((px, py), (-px, -py)))
    return np.array([p for p, _ in agents[1:]])


def test_starts_follow_the_reference_stream() -> None:
    cfg = get_profile("reference")
    for seed in range(1000, 1030):
        pos, goal, _ = sample_circle_crossing(cfg, episode_rng(seed))
        np.testing.assert_array_equal(pos, reference_starts(seed))
        np.testing.assert_array_equal(goal, -pos)


def test_reproduces_rvo2_driven_reference_episodes() -> None:
    # Trajectories of the reference loop (CrowdSim.step + ORCA policy with
    # safety 0.05 + mechanism.py noise) run on the RVO2 C++ library.
    ref = np.load(DATA / "reference_episodes.npz")
    cfg = get_profile("reference")
    world = CrowdWorld(cfg, 0)
    policy = BehaviourPolicy(cfg)
    info_to_outcome = {0: Outcome.RUNNING, 4: Outcome.RUNNING, 1: Outcome.SUCCESS,
                       2: Outcome.COLLISION, 3: Outcome.TIMEOUT}
    for seed in (1000, 1001, 1002, 1003, 1004, 1005):
        world.reset(seed)
        for k in range(len(ref[f"rewards_{seed}"])):
            action = policy.act(world.batch)[0]
            r = world.step(action)
            np.testing.assert_array_equal(action, ref[f"actions_{seed}"][k])
            np.testing.assert_array_equal(world.robot_position, ref[f"robot_{seed}"][k])
            np.testing.assert_array_equal(world.ped_positions, ref[f"peds_{seed}"][k])
            assert r.reward == ref[f"rewards_{seed}"][k]
            info = int(ref[f"info_{seed}"][k])
            assert r.outcome == info_to_outcome[info] and r.danger == (info == 4)
        assert r.done
