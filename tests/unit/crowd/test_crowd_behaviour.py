"""Behaviour policy: ORCA robot with safety space, reference noise stream, unicycle rule."""

from __future__ import annotations

import math

import numpy as np
import pytest

from splc_domain.crowd import BehaviourPolicy, CrowdBatch, OrcaParams, get_profile, orca_step

pytestmark = pytest.mark.unit


def test_orca_velocity_uses_safety_space_on_every_radius() -> None:
    cfg = get_profile("reference")
    batch = CrowdBatch(cfg, [1000, 1001])
    for _ in range(10):
        batch.step(BehaviourPolicy(cfg).act(batch))
    got = BehaviourPolicy(cfg, noise_std=0.0).act(batch)
    for w in range(2):
        pos = np.vstack([batch.robot_position[w], batch.ped_positions[w]])
        vel = np.vstack([batch.robot_velocity[w], batch.ped_velocities[w]])
        d = batch.robot_goal[w] - batch.robot_position[w]
        pref = np.zeros_like(pos)
        pref[0] = d / np.linalg.norm(d) if np.linalg.norm(d) > 1 else d
        want = orca_step(pos, vel, pref, np.full(7, 0.3 + 0.01 + 0.05), np.ones(7), OrcaParams())
        np.testing.assert_array_equal(got[w], np.clip(want[0], -1, 1))


def test_noise_is_the_reference_stream_and_restarts_on_reset() -> None:
    cfg = get_profile("reference")
    seed = 2000
    batch = CrowdBatch(cfg, [seed])
    noisy, clean = BehaviourPolicy(cfg), BehaviourPolicy(cfg, noise_std=0.0)
    rs = np.random.RandomState(seed)  # what np.random.seed(seed) sets up
    rs.random_sample(int(batch.reset_draws[0]))  # consumed by the scenario
    first = None
    for _ in range(30):
        a, base = noisy.act(batch), clean.act(batch)
        expected = np.clip(base[0] + [rs.normal(0, 0.1), rs.normal(0, 0.1)], -1, 1)
        np.testing.assert_array_equal(a[0], expected)
        first = a[0] if first is None else first
        if batch.step(a).done[0]:
            break
    batch.reset(0, seed)
    np.testing.assert_array_equal(noisy.act(batch)[0], first)


def test_unicycle_heading_rule() -> None:
    cfg = get_profile("reference", kinematics="unicycle")
    batch = CrowdBatch(cfg, [0])
    far = np.array([[10.0 + 2 * k, 10.0] for k in range(6)])
    pol = BehaviourPolicy(cfg, noise_std=0.0)
    for theta, (v, w) in [
        (math.pi / 2, (1.0, 0.0)),  # facing the goal: full speed, no turn
        (0.0, (math.cos(math.pi / 2 - 0.25), 1.0)),  # goal to the left: turn at the limit
        (-math.pi / 2, (0.0, -1.0)),  # facing away (error wraps to -pi): turn, don't drive
    ]:
        batch.set_world_state(0, robot_pos=(0.0, -4.0), robot_goal=(0.0, 4.0), ped_pos=far,
                              ped_goal=far, robot_theta=theta)
        np.testing.assert_allclose(pol.act(batch)[0], [v, w], atol=1e-6)


def test_noisy_actions_stay_in_bounds() -> None:
    for profile in ("reference", "paper"):
        cfg = get_profile(profile)
        batch = CrowdBatch(cfg, list(range(8)))
        pol = BehaviourPolicy(cfg, noise_std=0.5)
        lo = np.array([-1.0, -1.0]) if cfg.kinematics == "holonomic" else np.array([0.0, -1.0])
        for _ in range(40):
            a = pol.act(batch)
            assert np.all(a >= lo) and np.all(a <= 1.0)
            res = batch.step(a)
            for w in np.flatnonzero(res.done):
                batch.reset(int(w), 100 + int(w))


def test_rejects_bad_arguments() -> None:
    cfg = get_profile("reference")
    with pytest.raises(ValueError, match="noise_std"):
        BehaviourPolicy(cfg, noise_std=-1.0)
    with pytest.raises(ValueError, match="config"):
        BehaviourPolicy(cfg).act(CrowdBatch(get_profile("paper"), [0]))
