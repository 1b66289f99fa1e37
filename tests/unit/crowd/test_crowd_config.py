"""Config validation, profiles and seed conventions."""

from __future__ import annotations

import pytest

from splc_domain.crowd import (
    PROFILES,
    TEST_SEEDS,
    VAL_SEEDS,
    CrowdBatch,
    CrowdConfig,
    get_profile,
    split_seeds,
    train_eval_seed,
    train_seed,
)

pytestmark = pytest.mark.unit


def test_defaults_are_the_reference_settings() -> None:
    cfg = CrowdConfig()
    assert (cfg.num_peds, cfg.circle_radius, cfg.dt, cfg.time_limit) == (6, 4.0, 0.25, 25.0)
    assert (cfg.robot_start_xy, cfg.robot_goal_xy) == ((0.0, -4.0), (0.0, 4.0))
    assert cfg.orca_params.neighbor_dist == 10.0 and cfg.orca_params.max_neighbors == 10
    assert cfg.orca_params.time_horizon == 5.0 and cfg.orca_params.time_step == 0.25
    assert cfg.obs_dim == 78 and cfg.max_episode_steps == 97


def test_profiles() -> None:
    assert set(PROFILES) == {"paper", "reference", "turtlebot4"}
    assert (PROFILES["paper"].kinematics, PROFILES["paper"].goal_mode) == ("unicycle", "dynamic")
    assert (PROFILES["reference"].kinematics, PROFILES["reference"].goal_mode) == ("holonomic", "static")
    assert not PROFILES["paper"].robot_visible and not PROFILES["reference"].robot_visible
    assert get_profile("paper", num_peds=3).num_peds == 3
    with pytest.raises(ValueError, match="profile"):
        get_profile("nope")


def test_the_turtlebot4_world_is_the_robots() -> None:
    from splc_domain import turtlebot4 as tb4
    cfg = PROFILES["turtlebot4"]
    assert (cfg.kinematics, cfg.goal_mode, cfg.robot_visible, cfg.num_peds) == ("unicycle", "dynamic", True, 5)
    assert cfg.action_low == (0.0, -tb4.MAX_ANGULAR) and cfg.action_high == (tb4.MAX_LINEAR, tb4.MAX_ANGULAR)
    assert (cfg.robot_accel_max, cfg.robot_radius) == (tb4.MAX_LINEAR_ACCEL, tb4.FOOTPRINT_RADIUS)
    assert cfg.dt == pytest.approx(1.0 / tb4.LIDAR_HZ)
    # The time limit leaves room for twice the straight crossing at top speed.
    assert cfg.time_limit - 1.0 >= 2.0 * (2.0 * cfg.circle_radius) / tb4.MAX_LINEAR
    assert PROFILES["reference"].action_high == (1.0, 1.0) and PROFILES["paper"].action_low == (0.0, -1.0)


@pytest.mark.parametrize(("field", "value"), [
    ("goal_mode", "wander"), ("kinematics", "diff"), ("num_peds", 0), ("num_peds", 2.5),
    ("dt", 0.0), ("ped_radius", -0.3), ("time_limit", 1.0), ("discomfort_dist", float("nan")),
    ("robot_omega_max", 0.0), ("robot_accel_max", -0.9), ("robot_accel_max", float("inf")),
    ("robot_visible", 1), ("orca_max_neighbors", -1), ("orca_precision", "half"),
    ("robot_goal", (0.0,)), ("circle_radius", float("inf")),
])
def test_invalid_fields_name_themselves(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        CrowdConfig(**{field: value})
    with pytest.raises(ValueError, match=field):
        get_profile("paper", **{field: value})


def test_seed_conventions() -> None:
    assert TEST_SEEDS == split_seeds("test") == range(1000, 1500)
    assert VAL_SEEDS == split_seeds("val") == range(0, 100)
    with pytest.raises(ValueError, match="split"):
        split_seeds("train")
    assert train_seed(0) == 2000 and train_seed(7) == 2007
    assert train_eval_seed(0) == 22000
    with pytest.raises(ValueError):
        train_seed(-1)
    for bad in (-1, 2**32, 1.5, True):
        with pytest.raises(ValueError, match="seed"):
            CrowdBatch(CrowdConfig(), [bad])  # type: ignore[list-item]
