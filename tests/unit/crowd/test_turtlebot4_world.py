"""The TurtleBot 4 world's robot: its speed, turn rate and acceleration bounds, in the world and the behaviour policy."""
from __future__ import annotations

import math

import numpy as np
import pytest

from adapters.learning.offline_rl.config import action_bounds
from splc_domain import turtlebot4 as tb4
from splc_domain.crowd import BehaviourPolicy, CrowdBatch, get_profile
from splc_domain.crowd.batch import Outcome
from splc_domain.crowd.config import TURTLEBOT4_ROBOT_PATH

pytestmark = pytest.mark.unit
TB4 = get_profile("turtlebot4")
TB4_PATH = get_profile("turtlebot4", **TURTLEBOT4_ROBOT_PATH)  # with its wheels and its governor


def test_the_base_accelerates_at_its_limit_turns_at_its_rate_and_tops_out_at_its_speed() -> None:
    batch = CrowdBatch(TB4, [0])
    speeds = []
    for _ in range(5):
        batch.step(np.array([[5.0, 0.0]]))  # far beyond the box: the world clips
        speeds.append(float(np.hypot(*batch.robot_velocity[0])))
    room = tb4.MAX_LINEAR_ACCEL * TB4.dt
    assert speeds[0] == pytest.approx(room) and speeds[1] == pytest.approx(min(2 * room, tb4.MAX_LINEAR))
    assert max(speeds) == pytest.approx(tb4.MAX_LINEAR) and speeds[-1] == pytest.approx(tb4.MAX_LINEAR)
    spin = CrowdBatch(TB4, [0])
    heading = float(spin.robot_theta[0])
    spin.step(np.array([[0.0, 5.0]]))  # turning in place: one wheel at 1.9 * 0.233 / 2 = 0.22 m/s, within its top speed
    assert (float(spin.robot_theta[0]) - heading) % (2 * math.pi) == pytest.approx(tb4.MAX_ANGULAR * TB4.dt)


def test_a_differential_drive_cannot_turn_hard_at_top_speed() -> None:
    assert TB4 == TB4_PATH  # the turtlebot4 profile has its wheels and its governor
    batch = CrowdBatch(TB4_PATH, [0])
    for _ in range(3):
        batch.step(np.array([[tb4.MAX_LINEAR, 0.0]]))
    heading = float(batch.robot_theta[0])
    batch.step(np.array([[tb4.MAX_LINEAR, tb4.MAX_ANGULAR]]))
    # Wheels 0.306 -+ 0.221 m/s: both scaled by 0.306 / 0.527 so that the outer one keeps its top speed.
    scale = tb4.MAX_LINEAR / (tb4.MAX_LINEAR + tb4.MAX_ANGULAR * tb4.WHEEL_SEPARATION / 2)
    assert float(np.hypot(*batch.robot_velocity[0])) == pytest.approx(tb4.MAX_LINEAR * scale)
    assert (float(batch.robot_theta[0]) - heading) % (2 * math.pi) == pytest.approx(tb4.MAX_ANGULAR * scale * TB4_PATH.dt)


def test_the_governor_stops_the_robot_near_a_pedestrian_as_on_the_robot() -> None:
    from splc_domain.control.governor import GovernorConfig

    def moving_robot_with_a_pedestrian_at(gap: float) -> CrowdBatch:
        batch = CrowdBatch(TB4_PATH, [0])
        reach = TB4_PATH.robot_radius + TB4_PATH.ped_radius + gap
        far = np.array([[10.0 + 2 * k, 10.0] for k in range(TB4_PATH.num_peds)])
        far[0] = (reach, 0.0)  # beside the robot, which drives along +y
        batch.set_world_state(0, robot_pos=(0.0, 0.0), robot_goal=(0.0, 6.0), ped_pos=far, ped_goal=far,
                              robot_vel=(0.0, tb4.MAX_LINEAR), robot_theta=math.pi / 2)
        batch.step(np.array([[tb4.MAX_LINEAR, 0.0]]))
        return batch

    stop = GovernorConfig().stop_radius_m
    braked = moving_robot_with_a_pedestrian_at(stop - 0.05)  # inside the stop radius: braking at the base's limit
    assert float(np.hypot(*braked.robot_velocity[0])) == pytest.approx(tb4.MAX_LINEAR - tb4.MAX_LINEAR_ACCEL * TB4_PATH.dt)
    clear = moving_robot_with_a_pedestrian_at(stop + 0.05)
    assert float(np.hypot(*clear.robot_velocity[0])) == pytest.approx(tb4.MAX_LINEAR)


def test_braking_is_bounded_too_and_the_speed_never_goes_negative() -> None:
    batch = CrowdBatch(TB4, [0])
    for _ in range(4):
        batch.step(np.array([[1.0, 0.0]]))
    before = float(np.hypot(*batch.robot_velocity[0]))
    batch.step(np.array([[-1.0, 0.0]]))
    after = float(np.hypot(*batch.robot_velocity[0]))
    assert after == pytest.approx(max(before - tb4.MAX_LINEAR_ACCEL * TB4.dt, 0.0))


def test_the_reference_and_paper_robots_have_no_acceleration_limit() -> None:
    batch = CrowdBatch(get_profile("paper"), [0])
    batch.step(np.array([[1.0, 0.0]]))
    assert float(np.hypot(*batch.robot_velocity[0])) == pytest.approx(1.0)


def test_behaviour_actions_are_what_the_base_executes() -> None:
    batch = CrowdBatch(TB4, list(range(32)))
    policy = BehaviourPolicy(TB4, noise_std=0.17, safety_space=0.05)
    for _ in range(40):
        speed = np.hypot(batch.robot_velocity[:, 0], batch.robot_velocity[:, 1])
        a = policy.act(batch)
        assert (a[:, 0] >= 0).all() and (a[:, 0] <= tb4.MAX_LINEAR + 1e-12).all()
        assert (np.abs(a[:, 1]) <= tb4.MAX_ANGULAR + 1e-12).all()
        assert (np.abs(a[:, 0] - speed) <= tb4.MAX_LINEAR_ACCEL * TB4.dt + 1e-9).all()
        batch.step(a)
        executed = np.hypot(batch.robot_velocity[:, 0], batch.robot_velocity[:, 1])
        assert executed == pytest.approx(a[:, 0])


def test_a_policy_learns_in_its_worlds_box() -> None:
    low, high = action_bounds("unicycle", "turtlebot4")
    assert tuple(low) == pytest.approx((0.0, -tb4.MAX_ANGULAR)) and tuple(high) == pytest.approx((tb4.MAX_LINEAR, tb4.MAX_ANGULAR))
    assert tuple(action_bounds("unicycle", "paper")[1]) == (1.0, 1.0)
    assert tuple(action_bounds("holonomic", "turtlebot4")[1]) == (1.0, 1.0)  # not its robot: the standard box


@pytest.mark.parametrize("profile", ["reference", "paper", "turtlebot4"])
def test_the_evaluators_behaviour_row_is_the_datasets_policy(profile: str) -> None:
    from services.evaluator.policies import make_policy
    from splc_domain.crowd.behaviour import BEHAVIOUR_PRESETS

    policy = make_policy("behaviour", get_profile(profile), profile=profile)
    assert (policy.noise_std, policy.safety_space) == tuple(BEHAVIOUR_PRESETS[profile].values())  # type: ignore[attr-defined]


def _behaviour_collisions(config, episodes: int) -> int:
    """Collisions of the noiseless ORCA robot (the behaviour policy without its noise) in ``episodes`` episodes."""
    batch = CrowdBatch(config, list(range(episodes)))
    policy = BehaviourPolicy(config, noise_std=0.0, safety_space=0.05)
    outcome = np.zeros(episodes, dtype=np.int8)
    for _ in range(config.max_episode_steps):
        result = batch.step(policy.act(batch))
        fresh = result.done & (outcome == 0)
        outcome[fresh] = result.outcome[fresh]
    return int((outcome == Outcome.COLLISION).sum())


def test_people_who_see_the_robot_keep_a_berth_and_do_not_walk_into_a_careful_one() -> None:
    # A robot that drives ORCA itself, stopped by the governor when someone is near, is never walked into:
    # the pedestrians' berth is what makes that so. Without it, ORCA's reciprocity has people pass the robot
    # at the 0.01 m margin and, once the governor stops it, walk into it (73.6% of 500 episodes, docs/robot.md).
    assert TB4.ped_robot_berth > 0.0
    assert _behaviour_collisions(TB4, 48) == 0
    assert _behaviour_collisions(TB4.with_overrides(ped_robot_berth=0.0), 48) > 12
