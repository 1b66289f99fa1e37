"""World rules on hand-built states: outcomes, rewards, kinematics, observations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from splc_domain.crowd import CrowdBatch, CrowdConfig, CrowdWorld, Outcome, get_profile

pytestmark = pytest.mark.unit

HOLO = get_profile("reference")
UNI = get_profile("reference", kinematics="unicycle")


def parked(n: int) -> np.ndarray:
    """Pedestrians far from everything, standing on their goals."""
    return np.array([[10.0 + 2 * k, 10.0] for k in range(n)])


def world(cfg: CrowdConfig = HOLO, ped0: tuple[float, float] | None = None,
          ped0_vel: tuple[float, float] = (0.0, 0.0), **state: object) -> CrowdWorld:
    w = CrowdWorld(cfg, 0)
    peds = parked(cfg.num_peds)
    vel = np.zeros_like(peds)
    if ped0 is not None:
        peds[0] = ped0
        vel[0] = ped0_vel
    kw: dict[str, object] = dict(robot_pos=(0.0, 0.0), robot_goal=(0.0, 4.0), ped_pos=peds,
                                 ped_goal=peds.copy(), ped_vel=vel)
    kw.update(state)
    w.set_state(**kw)
    return w


def test_collision_ends_with_penalty() -> None:
    w = world(ped0=(0.7, 0.0))
    r = w.step((1.0, 0.0))  # relative motion ends 0.45 m apart: overlap
    assert (r.outcome, r.reward, r.done, r.danger) == (Outcome.COLLISION, -0.25, True, False)
    assert r.dmin == pytest.approx(0.45 - 0.6)


def test_collision_is_swept_over_the_step() -> None:
    # Both endpoints are 0.7 m apart, but the pedestrian passes through the robot.
    w = world(ped0=(0.7, 0.0), ped0_vel=(-5.6, 0.0))
    assert w.step((0.0, 0.0)).outcome == Outcome.COLLISION


def test_success_and_priorities() -> None:
    r = world(robot_pos=(0.0, 3.8)).step((0.0, 1.0))  # ends 0.05 m from the goal
    assert (r.outcome, r.reward, r.done) == (Outcome.SUCCESS, 1.0, True)
    # Collision beats reaching the goal.
    r = world(robot_pos=(0.0, 3.8), ped0=(0.0, 4.2)).step((0.0, 1.0))
    assert (r.outcome, r.reward) == (Outcome.COLLISION, -0.25)
    # Timeout beats collision.
    r = world(ped0=(0.7, 0.0), global_time=24.0).step((1.0, 0.0))
    assert (r.outcome, r.reward, r.done) == (Outcome.TIMEOUT, 0.0, True)


def test_97th_step_is_timeout() -> None:
    assert HOLO.max_episode_steps == 97
    w = world()
    for k in range(1, 97):
        r = w.step((0.0, 0.0))
        assert not r.done and r.outcome == Outcome.RUNNING, k
    r = w.step((0.0, 0.0))
    assert (r.outcome, r.reward, r.done) == (Outcome.TIMEOUT, 0.0, True)
    assert w.step_index == 97 and w.global_time == 24.25


def test_danger_reward_and_nothing() -> None:
    r = world(ped0=(0.7, 0.0)).step((0.0, 0.0))
    d = 0.7 - 0.3 - 0.3
    assert r.danger and not r.done and r.outcome == Outcome.RUNNING
    assert r.dmin == pytest.approx(d, abs=1e-12)
    assert r.reward == pytest.approx((d - 0.2) * 0.5 * 0.25, abs=1e-12)
    r = world(ped0=(2.0, 0.0)).step((0.0, 0.0))
    assert (r.reward, r.danger, r.done) == (0.0, False, False)
    assert r.dmin == pytest.approx(1.4)


def test_holonomic_clamps_each_axis_and_moves() -> None:
    w = world()
    w.step((2.0, -3.0))
    np.testing.assert_array_equal(w.robot_velocity, [1.0, -1.0])
    np.testing.assert_array_equal(w.robot_position, [0.25, -0.25])
    assert w.robot_theta == pytest.approx(math.pi / 2)  # unchanged for holonomic robots
    with pytest.raises(ValueError, match="finite"):
        w.step((float("nan"), 0.0))


def test_unicycle_turns_first_then_moves() -> None:
    w = world(UNI)
    w.step((1.0, 0.5))
    th = math.pi / 2 + 0.5 * 0.25
    assert w.robot_theta == pytest.approx(th)
    np.testing.assert_allclose(w.robot_position, [0.25 * math.cos(th), 0.25 * math.sin(th)])
    np.testing.assert_allclose(w.robot_velocity, [math.cos(th), math.sin(th)])
    w = world(UNI, robot_theta=6.2)
    w.step((2.0, 5.0))  # clamped to v = 1, omega = 1; heading wraps to [0, 2pi)
    assert w.robot_theta == pytest.approx(6.45 - 2 * math.pi)
    w.step((-1.0, -5.0))  # v clamps to 0: no motion
    assert np.linalg.norm(w.robot_velocity) == 0.0


def test_pedestrians_ignore_the_invisible_robot() -> None:
    for visible in (False, True):
        cfg = get_profile("reference", robot_visible=visible)
        w = world(cfg, ped0=(0.0, 2.0))
        w.set_state(robot_pos=(0.0, 0.0), robot_goal=(0.0, 4.0), ped_pos=w.ped_positions.copy(),
                    ped_goal=np.vstack([[0.0, -2.0], parked(5)]))
        w.step((0.0, 0.0))
        straight = np.allclose(w.ped_velocities[0], [0.0, -1.0])
        assert straight != visible


def test_goal_modes() -> None:
    peds = parked(6)
    peds[0] = (4.0, 0.0)
    goals = peds.copy()
    goals[0] = (4.1, 0.0)  # reached (within 0.3 m) after this step
    for mode in ("static", "dynamic"):
        cfg = get_profile("reference", goal_mode=mode)
        batch = CrowdBatch(cfg, [5])
        batch.set_world_state(0, robot_pos=(0.0, -4.0), robot_goal=(0.0, 4.0), ped_pos=peds,
                              ped_goal=goals)
        batch.step(np.zeros((1, 2)))
        g = batch.ped_goals[0, 0]
        if mode == "static":
            np.testing.assert_array_equal(g, [4.1, 0.0])
        else:
            # Everyone within 0.3 m of a goal (the parked ones too) gets a new
            # goal on the circle, at least 0.8 m from every pedestrian.
            new = batch.ped_goals[0]
            assert not np.isclose(new, goals).all(axis=1).any()
            assert np.all(np.abs(np.linalg.norm(new, axis=1) - 4.0) <= 0.5 * math.sqrt(2) + 1e-9)
            gaps = np.linalg.norm(new[:, None] - batch.ped_positions[0][None], axis=2)
            assert gaps.min() >= 0.8


def test_observation_layout() -> None:
    w = world(robot_pos=(1.0, 1.0), robot_goal=(1.0, 5.0), robot_vel=(0.5, 0.0),
              ped0=(2.0, 1.0), ped0_vel=(0.0, 1.0))
    obs = w.observe()
    assert obs.dtype == np.float32 and obs.shape == (78,)
    row = obs[:13]  # +x points to the goal (world +y), so world +x becomes -y
    expected = [4.0, 1.0, 0.0, 0.3, 0.0, -0.5, 0.0, -1.0, 1.0, 0.0, 0.3, 1.0, 0.6]
    np.testing.assert_allclose(row, expected, atol=1e-6)
    ped1 = w.ped_positions[1] - [1.0, 1.0]
    np.testing.assert_allclose(obs[13 + 6: 13 + 8], [ped1[1], -ped1[0]], atol=1e-5)
    np.testing.assert_allclose(obs[13:19], obs[:6])  # the robot part repeats per row
    wu = world(UNI, robot_pos=(1.0, 1.0), robot_goal=(1.0, 5.0), robot_theta=0.25)
    assert wu.observe()[2] == pytest.approx(0.25 - math.pi / 2)


def test_batch_step_shapes_and_result_arrays() -> None:
    batch = CrowdBatch(HOLO, [1, 2, 3])
    res = batch.step(np.zeros((3, 2)))
    assert res.reward.shape == res.outcome.shape == res.done.shape == res.dmin.shape == (3,)
    assert batch.observe().shape == (3, 78)
    assert batch.step_index.tolist() == [1, 1, 1]
    with pytest.raises(ValueError, match="shape"):
        batch.step(np.zeros((2, 2)))
    with pytest.raises(ValueError):
        batch.robot_position[0, 0] = 1.0  # state views are read-only
