"""Actions in the frame a learner reads them in; the reward model's frame travels in its config."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from splc_domain.control.action_frame import actions_in_frame
from adapters.learning.reward_training import RewardTrainConfig
from services.reward_learner.service import segment_actions
from services.runtime import ConfigError

pytestmark = pytest.mark.unit


def dataset(n: int = 40) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    return {"actions": rng.uniform(-1, 1, (n, 2)).astype(np.float32),
            "robot_pos": rng.uniform(-4, 4, (n, 2)), "robot_goal": rng.uniform(-4, 4, (n, 2))}


def test_goal_frame_points_x_at_the_goal() -> None:
    data = dataset()
    data["actions"][:] = data["robot_goal"] - data["robot_pos"]  # straight at the goal
    g = actions_in_frame(data, "goal")
    assert np.allclose(g[:, 1], 0, atol=1e-5) and np.allclose(g[:, 0], np.linalg.norm(data["actions"], axis=1), atol=1e-5)
    assert np.array_equal(actions_in_frame(data, "world"), data["actions"])


def test_an_index_of_any_shape_picks_those_transitions() -> None:
    data = dataset()
    index = np.array([[3, 4, 5], [10, 11, 12]])
    g = actions_in_frame(data, "goal", index)
    assert g.shape == (2, 3, 2) and g.dtype == np.float32
    assert np.allclose(g[1, 2], actions_in_frame(data, "goal")[12])
    # rotation keeps the speed
    assert np.allclose(np.linalg.norm(g, axis=-1), np.linalg.norm(data["actions"][index], axis=-1), atol=1e-6)


def test_goal_frame_needs_positions_and_a_known_frame() -> None:
    with pytest.raises(ValueError, match="robot_goal"):
        actions_in_frame({"actions": np.zeros((3, 2)), "robot_pos": np.zeros((3, 2))}, "goal")
    with pytest.raises(ValueError, match="action frame"):
        actions_in_frame(dataset(), "robot")


def test_segment_actions_refuse_labels_of_another_dataset() -> None:
    data = dataset()
    starts = np.array([0, 20])
    stored = data["actions"][starts[:, None] + np.arange(5)]
    assert segment_actions(data, starts, stored, "goal").shape == (2, 5, 2)
    with pytest.raises(ConfigError, match="dataset"):
        segment_actions(data, starts, stored + 0.5, "goal")
    with pytest.raises(ConfigError, match="dataset"):
        segment_actions(data, np.array([0, 38]), stored, "goal")  # runs past the end


def test_the_frame_is_part_of_the_reward_config_and_old_files_read_world() -> None:
    cfg = RewardTrainConfig(action_frame="goal")
    assert RewardTrainConfig.from_dict(cfg.to_dict()).action_frame == "goal"
    old = cfg.to_dict()
    del old["action_frame"]
    assert RewardTrainConfig.from_dict(old).action_frame == "world"
    with pytest.raises(ValueError, match="action_frame"):
        RewardTrainConfig(action_frame="robot")  # type: ignore[arg-type]


def test_a_goal_frame_reward_without_its_dataset_fails_at_start_naming_the_field(tmp_path: Path) -> None:
    from services.reward_learner.service import RewardLearnerConfig

    (tmp_path / "preferences.npz").write_bytes(b"")
    RewardLearnerConfig(labels=str(tmp_path)).validate()  # world frame: no dataset needed
    with pytest.raises(ConfigError, match="^dataset: action_frame 'goal'"):
        RewardLearnerConfig(labels=str(tmp_path), action_frame="goal").validate()
