"""A crowd world whose robot is driven from outside (the emulated TurtleBot's base): placed, then judged."""
from __future__ import annotations

import math

import numpy as np
import pytest

from splc_domain.crowd import CrowdWorld, Outcome, get_profile

pytestmark = pytest.mark.unit

HOLO = get_profile("reference")


def crossing(cfg=HOLO) -> CrowdWorld:  # type: ignore[no-untyped-def]
    """Pedestrian 0 walks down the y axis toward the origin; the others stand far away on their goals."""
    w = CrowdWorld(cfg, 0)
    peds = np.array([[10.0 + 2 * k, 10.0] for k in range(cfg.num_peds)])
    goals = peds.copy()
    peds[0], goals[0] = (0.0, 3.0), (0.0, -6.0)
    w.set_state(robot_pos=(0.0, -4.0), robot_goal=(0.0, 4.0), ped_pos=peds, ped_goal=goals,
                ped_vel=np.vstack([[0.0, -1.0], np.zeros((cfg.num_peds - 1, 2))]))
    return w


def test_placing_the_robot_keeps_the_pedestrians_the_goal_and_the_clock() -> None:
    w = crossing()
    w.step((0.0, 0.0))
    peds, time_s, steps = w.ped_positions.copy(), w.global_time, w.step_index
    w.place_robot((1.0, -2.0), (0.1, 0.2), 0.5)
    assert w.robot_position.tolist() == [1.0, -2.0] and w.robot_velocity.tolist() == [0.1, 0.2]
    assert w.robot_theta == 0.5 and w.robot_goal.tolist() == [0.0, 4.0]
    assert np.array_equal(w.ped_positions, peds) and (w.global_time, w.step_index) == (time_s, steps)


def test_a_followed_robot_moves_along_its_velocity_and_is_replaced_by_the_next_pose() -> None:
    w = crossing()
    r = w.follow((0.5, -3.0), (0.2, 0.0), math.pi / 2)
    assert r.outcome == Outcome.RUNNING
    assert w.robot_position == pytest.approx([0.5 + 0.2 * HOLO.dt, -3.0])  # the world's estimate until the next call
    w.follow((0.7, -3.1), (0.0, 0.0), math.pi / 2)
    assert w.robot_position == pytest.approx([0.7, -3.1])


def test_the_world_judges_a_followed_robot_by_its_own_rules() -> None:
    w = crossing()
    assert w.follow((0.0, 2.6), (0.0, 0.0), 0.0).outcome == Outcome.COLLISION  # discs overlap: 0.4 m < 0.3 + 0.3
    w = crossing()
    r = w.follow((0.0, 2.0), (0.0, 0.0), 0.0)
    assert r.dmin == pytest.approx(1.0 - 0.25 - 0.6)  # the gap between the discs, the pedestrian's sweep included
    w = crossing()
    w.set_state(robot_pos=(0.0, 0.0), robot_goal=(3.0, -4.0), ped_pos=w.ped_positions.copy(), ped_goal=w.ped_goals.copy())
    assert w.follow((3.0 - HOLO.robot_radius / 2, -4.0), (0.0, 0.0), 0.0).outcome == Outcome.SUCCESS
    w = crossing()
    w.set_state(robot_pos=(0.0, -4.0), robot_goal=(0.0, 4.0), ped_pos=w.ped_positions.copy(), ped_goal=w.ped_goals.copy(),
                global_time=HOLO.time_limit - 1.0)
    assert w.follow((0.0, -4.0), (0.0, 0.0), 0.0).outcome == Outcome.TIMEOUT


def test_pedestrians_that_see_the_robot_react_to_where_it_was_placed() -> None:
    blind, seeing = crossing(), crossing(get_profile("reference", robot_visible=True))
    for w in (blind, seeing):
        for _ in range(3):
            w.follow((0.0, 1.0), (0.0, 0.0), math.pi / 2)  # standing in pedestrian 0's way
    assert blind.ped_velocities[0, 0] == pytest.approx(0.0, abs=1e-6)
    assert abs(seeing.ped_velocities[0, 0]) > 0.05  # it steps aside


def test_a_unicycle_robot_is_followed_with_its_forward_speed_and_yaw_rate() -> None:
    w = crossing(get_profile("reference", kinematics="unicycle"))
    w.follow((0.0, -4.0), (0.0, 0.3), -3 * math.pi / 2, yaw_rate=0.0)  # heading +y, written as -3pi/2
    assert w.robot_theta == pytest.approx(math.pi / 2)
    assert w.robot_position == pytest.approx([0.0, -4.0 + 0.3 * HOLO.dt])


def test_a_followed_robot_moves_as_measured_whatever_the_worlds_robot_model() -> None:
    # The TurtleBot 4 world's governor would stop its own robot next to this pedestrian; a followed base is
    # stepped along its measured velocity (its own governor, upstream, already decided).
    tb4_world = get_profile("turtlebot4")
    w = CrowdWorld(tb4_world, 0)
    far = np.array([[10.0 + 2 * k, 10.0] for k in range(tb4_world.num_peds)])
    far[0] = (tb4_world.robot_radius + tb4_world.ped_radius + 0.05, 0.0)
    w.set_state(robot_pos=(0.0, 0.0), robot_goal=(0.0, 6.0), ped_pos=far, ped_goal=far)
    w.follow((0.0, 0.0), (0.0, 0.3), math.pi / 2)
    assert w.robot_position[1] == pytest.approx(0.3 * tb4_world.dt)
