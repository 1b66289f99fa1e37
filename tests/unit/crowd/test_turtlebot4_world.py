"""The TurtleBot 4 world's robot: its speed, turn rate and acceleration bounds, in the world and the behaviour policy."""
from __future__ import annotations

import math

import numpy as np
import pytest

from adapters.learning.offline_rl.config import action_bounds
from splc_domain import turtlebot4 as tb4
from splc_domain.crowd import BehaviourPolicy, CrowdBatch, get_profile

pytestmark = pytest.mark.unit
TB4 = get_profile("turtlebot4")


def test_the_base_accelerates_at_its_limit_turns_at_its_rate_and_tops_out_at_its_speed() -> None:
    batch = CrowdBatch(TB4, [0])
    heading = float(batch.robot_theta[0])
    speeds = []
    for _ in range(5):
        batch.step(np.array([[5.0, 5.0]]))  # far beyond the box: the world clips
        speeds.append(float(np.hypot(*batch.robot_velocity[0])))
    room = tb4.MAX_LINEAR_ACCEL * TB4.dt
    assert speeds[0] == pytest.approx(room) and speeds[1] == pytest.approx(min(2 * room, tb4.MAX_LINEAR))
    assert max(speeds) == pytest.approx(tb4.MAX_LINEAR) and speeds[-1] == pytest.approx(tb4.MAX_LINEAR)
    turned = (float(batch.robot_theta[0]) - heading) % (2 * math.pi)
    assert turned == pytest.approx(5 * tb4.MAX_ANGULAR * TB4.dt % (2 * math.pi))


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
