"""Policy action -> base twist: unicycle directly, holonomic by the heading controller, speed scaling."""
from __future__ import annotations

import math

import numpy as np
import pytest

import splc_domain.crowd as crowd
from splc_domain.control import (
    HOLONOMIC_MAX,
    UNICYCLE_OMEGA_MAX,
    UNICYCLE_V_MAX,
    action_to_twist,
    clip_to_policy_box,
    goal_action,
    wrap_angle,
)

pytestmark = pytest.mark.unit
S = 0.306  # default speed scale: policy 1 m/s -> TurtleBot 4 top speed


def test_policy_bounds_are_the_simulators() -> None:
    assert (HOLONOMIC_MAX, UNICYCLE_V_MAX, UNICYCLE_OMEGA_MAX) == (crowd.HOLONOMIC_MAX, crowd.UNICYCLE_V_MAX,
                                                                   crowd.UNICYCLE_OMEGA_MAX)


def test_unicycle_action_is_sent_directly_with_v_scaled_and_omega_not() -> None:
    t = action_to_twist((1.0, -0.5), "unicycle", yaw=2.0)
    assert (t.linear_x, t.linear_y, t.angular_z) == (pytest.approx(S), 0.0, -0.5)
    t = action_to_twist((0.5, 0.8), "unicycle", yaw=0.0, angular_scale=S, speed_scale=0.2)
    assert (t.linear_x, t.angular_z) == (pytest.approx(0.1), pytest.approx(0.8 * S))


def test_actions_are_clipped_to_the_policy_box_first() -> None:
    assert clip_to_policy_box((2.0, -3.0), "holonomic") == (1.0, -1.0, True)
    assert clip_to_policy_box((-0.5, 0.2), "unicycle") == (0.0, 0.2, True)
    assert clip_to_policy_box((0.5, 0.2), "unicycle") == (0.5, 0.2, False)
    t = action_to_twist((-1.0, 9.0), "unicycle", yaw=0.0)
    assert t.linear_x == 0.0 and t.angular_z == 1.0  # never reverses
    with pytest.raises(ValueError):
        clip_to_policy_box((0, 0), "tank")


def test_holonomic_on_a_holonomic_base_rotates_into_the_base_frame() -> None:
    t = action_to_twist((0.0, 1.0), "holonomic", yaw=math.pi / 2, base="holonomic")  # the simulator's start heading
    assert t.linear_x == pytest.approx(S) and t.linear_y == pytest.approx(0.0, abs=1e-12) and t.angular_z == 0.0
    t = action_to_twist((1.0, 0.0), "holonomic", yaw=math.pi / 2, base="holonomic")
    assert t.linear_x == pytest.approx(0.0, abs=1e-12) and t.linear_y == pytest.approx(-S)


def test_heading_controller_aligned_drives_straight() -> None:
    t = action_to_twist((0.0, 0.8), "holonomic", yaw=math.pi / 2)
    assert t.linear_x == pytest.approx(0.8 * S) and t.angular_z == pytest.approx(0.0, abs=1e-12) and t.linear_y == 0.0


def test_heading_controller_slows_with_the_cosine_and_turns_toward_the_target() -> None:
    err = math.radians(30)
    t = action_to_twist((math.cos(err), math.sin(err)), "holonomic", yaw=0.0, heading_gain=2.0)
    assert t.linear_x == pytest.approx(S * math.cos(err))
    assert t.angular_z == pytest.approx(2.0 * err)  # left of the heading: positive (counter-clockwise)
    t = action_to_twist((math.cos(err), -math.sin(err)), "holonomic", yaw=0.0)
    assert t.angular_z == pytest.approx(-2.0 * err)


def test_heading_controller_turns_in_place_beyond_ninety_degrees_and_clips_omega() -> None:
    t = action_to_twist((-1.0, 0.1), "holonomic", yaw=0.0, max_angular=1.9)
    assert t.linear_x == 0.0 and t.angular_z == 1.9
    t = action_to_twist((-1.0, -0.1), "holonomic", yaw=0.0, max_angular=1.9)
    assert t.linear_x == 0.0 and t.angular_z == -1.9


def test_heading_error_is_wrapped() -> None:
    t = action_to_twist((math.cos(-3.1), math.sin(-3.1)), "holonomic", yaw=3.1)  # 0.083 rad apart across +-pi
    assert abs(t.angular_z) < 0.2 and t.linear_x > 0.99 * S
    for a in np.linspace(-20, 20, 401):
        w = wrap_angle(float(a))
        assert -math.pi <= w < math.pi and math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9)


def test_a_tiny_holonomic_speed_gives_zero() -> None:
    t = action_to_twist((1e-5, -1e-5), "holonomic", yaw=1.0)
    assert (t.linear_x, t.linear_y, t.angular_z) == (0.0, 0.0, 0.0)


def test_diagonal_holonomic_speed_exceeds_the_top_speed_for_the_governor_to_clamp() -> None:
    t = action_to_twist((1.0, 1.0), "holonomic", yaw=math.pi / 4)
    assert t.linear_x == pytest.approx(math.sqrt(2) * S)


@pytest.mark.parametrize("action, yaw", [((math.nan, 0.0), 0.0), ((0.0, math.inf), 0.0), ((0.2, 0.3), math.nan),
                                         ((-math.inf, 0.0), 1.0)])
@pytest.mark.parametrize("kinematics", ["holonomic", "unicycle"])
def test_non_finite_input_gives_a_nan_twist_for_the_governor(action: tuple[float, float], yaw: float, kinematics: str) -> None:
    t = action_to_twist(action, kinematics, yaw)
    assert math.isnan(t.linear_x) and math.isnan(t.angular_z)


def test_bad_arguments_raise() -> None:
    with pytest.raises(ValueError, match="base"):
        action_to_twist((0, 0), "holonomic", 0.0, base="legs")
    with pytest.raises(ValueError, match="2 components"):
        action_to_twist((0, 0, 0), "holonomic", 0.0)  # type: ignore[arg-type]


def test_goal_heuristic() -> None:
    a = goal_action((0, -4), math.pi / 2, (0, 4), "holonomic")
    np.testing.assert_allclose(a, [0.0, 1.0])
    a = goal_action((0, 3.5), math.pi / 2, (0, 4), "holonomic")
    np.testing.assert_allclose(a, [0.0, 0.5])  # slows down over the last metre
    a = goal_action((0, 0), 0.0, (0, 4), "unicycle")  # goal to the left: turn in place
    assert a[0] == pytest.approx(0.0, abs=1e-12) and a[1] == 1.0
    a = goal_action((0, 0), math.pi / 2, (0, 4), "unicycle")
    np.testing.assert_allclose(a, [1.0, 0.0], atol=1e-12)
    np.testing.assert_array_equal(goal_action((1, 1), 0.0, (1, 1), "holonomic"), [0.0, 0.0])
