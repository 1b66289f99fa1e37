"""The live observation equals the simulator's, and the rules for more or fewer pedestrians hold."""
from __future__ import annotations

import math

import numpy as np
import pytest

from splc_domain.control import (
    FEATURES,
    observation_for_policy,
    rotate_xy,
    select_pedestrians,
    training_frame_rotation,
)
from splc_domain.crowd import CrowdWorld, get_profile

pytestmark = pytest.mark.unit


def world_obs(w: CrowdWorld, kinematics: str, **kw: object) -> np.ndarray:
    return observation_for_policy(w.robot_position, w.robot_velocity, w.robot_theta, w.robot_goal, w.ped_positions,
                                  w.ped_velocities, kinematics, **kw)  # type: ignore[arg-type]


@pytest.mark.parametrize("profile, kinematics", [("reference", "holonomic"), ("reference", "unicycle"), ("paper", "unicycle")])
def test_equals_the_simulator_observation_on_real_states(profile: str, kinematics: str) -> None:
    cfg = get_profile(profile, kinematics=kinematics)
    rng = np.random.default_rng(7)
    w = CrowdWorld(cfg, 1000)
    checked = 0
    for k in range(400):
        a = rng.uniform(-1, 1, 2) if kinematics == "holonomic" else np.array([rng.uniform(0, 1), rng.uniform(-1, 1)])
        if w.step(a).done:
            w.reset(1001 + k)
        obs = world_obs(w, kinematics)
        assert obs.dtype == np.float32 and obs.shape == (78,)
        assert np.array_equal(obs, w.observe()), f"step {k}: max diff {np.abs(obs - w.observe()).max()}"
        checked += 1
    assert checked == 400


def test_unicycle_heading_is_taken_modulo_two_pi_like_the_simulator() -> None:
    cfg = get_profile("reference", kinematics="unicycle")
    w = CrowdWorld(cfg, 1003)
    w.set_state(robot_pos=(0.5, -3.0), robot_goal=(0.0, 4.0), robot_theta=5.9, robot_vel=(0.1, 0.2),
                ped_pos=w.ped_positions.copy(), ped_goal=w.ped_goals.copy(), ped_vel=w.ped_velocities.copy())
    ref = w.observe()
    # a ROS-style yaw in (-pi, pi] for the same heading
    live = observation_for_policy(w.robot_position, w.robot_velocity, 5.9 - 2 * math.pi, w.robot_goal, w.ped_positions,
                                  w.ped_velocities, "unicycle")
    np.testing.assert_allclose(live, ref, atol=1e-6)
    assert live[2] == pytest.approx(5.9 - math.atan2(7.0, -0.5), abs=1e-6)  # theta = heading - rot, not re-wrapped


def test_holonomic_theta_is_zero() -> None:
    obs = observation_for_policy((0, 0), (0.3, 0.1), 2.0, (0, 4), np.zeros((6, 2)) + 3, np.zeros((6, 2)), "holonomic")
    assert (obs.reshape(6, FEATURES)[:, 2] == 0).all()


def test_fewer_pedestrians_are_padded_with_absent_rows_behind_the_robot() -> None:
    cfg = get_profile("reference")
    w = CrowdWorld(cfg, 1005)
    for _ in range(5):
        w.step((0.2, 0.8))
    full = world_obs(w, "holonomic").reshape(6, FEATURES)
    few = observation_for_policy(w.robot_position, w.robot_velocity, w.robot_theta, w.robot_goal, w.ped_positions[:4],
                                 w.ped_velocities[:4], "holonomic").reshape(6, FEATURES)
    assert np.array_equal(few[:4], full[:4])  # the real pedestrians keep their rows
    for row in few[4:]:
        assert row[6] == pytest.approx(-10.0) and row[7] == pytest.approx(0.0, abs=1e-5)  # 10 m behind, goal frame
        assert row[8] == 0 and row[9] == 0 and row[11] == pytest.approx(10.0)
        assert np.array_equal(row[[0, 1, 2, 3, 4, 5]], full[0, [0, 1, 2, 3, 4, 5]])  # the robot's own features
        assert row[10] == 0.0 and row[12] == full[0, 3]  # absent: radius 0, r + r1 = r


def test_no_pedestrians_gives_six_dummies_and_the_pad_distance_is_configurable() -> None:
    obs = observation_for_policy((1, 1), (0, 0), 0.0, (1, 5), np.zeros((0, 2)), np.zeros((0, 2)), "holonomic",
                                 pad_distance=7.0).reshape(6, FEATURES)
    np.testing.assert_allclose(obs[:, 6], -7.0, atol=1e-6)
    np.testing.assert_allclose(obs[:, 7], 0.0, atol=1e-6)
    np.testing.assert_allclose(obs[:, 11], 7.0, atol=1e-6)


def test_more_pedestrians_keep_the_six_nearest_in_input_order() -> None:
    rng = np.random.default_rng(3)
    peds = rng.uniform(-5, 5, (9, 2))
    vel = rng.uniform(-1, 1, (9, 2))
    robot = np.array([0.2, -0.4])
    d = np.hypot(*(peds - robot).T)
    nearest = np.sort(np.argsort(d)[:6])
    got = observation_for_policy(robot, (0, 0), 0.0, (0, 4), peds, vel, "holonomic")
    want = observation_for_policy(robot, (0, 0), 0.0, (0, 4), peds[nearest], vel[nearest], "holonomic")
    assert np.array_equal(got, want)
    pos, v = select_pedestrians(robot, peds, vel, 6)
    assert np.array_equal(pos, peds[nearest]) and np.array_equal(v, vel[nearest])


def test_other_pedestrian_counts_for_other_policies() -> None:
    obs = observation_for_policy((0, 0), (0, 0), 0.0, (0, 4), np.ones((3, 2)), np.zeros((3, 2)), "holonomic", num_peds=4)
    assert obs.shape == (52,)


def test_bad_inputs_raise() -> None:
    with pytest.raises(ValueError, match="kinematics"):
        observation_for_policy((0, 0), (0, 0), 0.0, (0, 4), np.zeros((6, 2)), np.zeros((6, 2)), "tank")
    with pytest.raises(ValueError, match="differ"):
        observation_for_policy((0, 0), (0, 0), 0.0, (0, 4), np.zeros((6, 2)), np.zeros((5, 2)), "holonomic")


def test_training_frame_rotation_puts_the_goal_straight_up() -> None:
    assert training_frame_rotation((0, -4), (0, 4)) == 0.0  # the simulator's layout: identity
    rot = training_frame_rotation((0, 0), (8, 0))  # TurtleBot odom: goal straight ahead along +x
    assert rot == pytest.approx(math.pi / 2)
    np.testing.assert_allclose(rotate_xy(np.array([8.0, 0.0]), rot), [0.0, 8.0], atol=1e-12)
    assert training_frame_rotation((1, 1), (1, 1)) == 0.0


@pytest.mark.parametrize("kinematics", ["holonomic", "unicycle"])
def test_observation_is_unchanged_by_a_rotation_into_the_training_frame(kinematics: str) -> None:
    cfg = get_profile("reference", kinematics=kinematics)
    w = CrowdWorld(cfg, 1010)
    for _ in range(6):
        w.step((0.5, 0.3))
    ref = world_obs(w, kinematics)
    a = -1.1  # any live frame: rotate the whole world by a, then back with the training rotation
    pos, vel, goal = (rotate_xy(x, a) for x in (w.robot_position, w.robot_velocity, w.robot_goal))
    peds, pvel = rotate_xy(w.ped_positions, a), rotate_xy(w.ped_velocities, a)
    yaw = w.robot_theta + a
    back = -a
    got = observation_for_policy(rotate_xy(pos, back), rotate_xy(vel, back), yaw + back, rotate_xy(goal, back),
                                 rotate_xy(peds, back), rotate_xy(pvel, back), kinematics)
    np.testing.assert_allclose(got, ref, atol=1e-5)
