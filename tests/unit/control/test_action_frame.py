"""Holonomic actions between the world frame and the observation's goal frame."""
from __future__ import annotations

import math

import numpy as np
import pytest

from splc_domain.control import goal_bearing, goal_to_world, observation_for_policy, world_to_goal

pytestmark = pytest.mark.unit


def test_bearing_of_the_training_world_is_plus_y() -> None:
    b = goal_bearing(np.array([[0.0, -4.0], [1.0, 0.0]]), np.array([[0.0, 4.0], [0.0, 4.0]]))
    np.testing.assert_allclose(b, [math.pi / 2, math.atan2(4.0, -1.0)])


def test_world_to_goal_and_back_are_inverse_rotations() -> None:
    rng = np.random.default_rng(0)
    a = rng.uniform(-1, 1, (50, 2))
    bearing = rng.uniform(-math.pi, math.pi, 50)
    g = world_to_goal(a, bearing)
    np.testing.assert_allclose(np.linalg.norm(g, axis=1), np.linalg.norm(a, axis=1))
    np.testing.assert_allclose(goal_to_world(g, bearing), a, atol=1e-12)
    # a scalar bearing applies to every row
    np.testing.assert_allclose(world_to_goal(a, 0.3), world_to_goal(a, np.full(50, 0.3)))


def test_goal_frame_is_the_observations_frame() -> None:
    """Heading toward the goal is +x in the goal frame, as the robot velocity feature says."""
    robot, goal, vel = np.array([1.0, -2.0]), np.array([-1.0, 3.0]), np.array([-0.2, 0.5])
    obs = observation_for_policy(robot, vel, 0.0, goal, np.zeros((6, 2)), np.zeros((6, 2)), "holonomic")
    g = world_to_goal(vel[None], goal_bearing(robot, goal))[0]
    np.testing.assert_allclose(obs[4:6], g, rtol=1e-6)  # (vx, vy) of row 0
    straight = goal_to_world(np.array([[1.0, 0.0]]), goal_bearing(robot, goal))[0]
    np.testing.assert_allclose(straight, (goal - robot) / np.linalg.norm(goal - robot))
