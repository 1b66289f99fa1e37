"""The collision-vs-goal AUC uses the last second (4 steps) before each kind of episode end."""
from __future__ import annotations

import numpy as np
import pytest

from splc_domain.learning.metrics import auc_collision_vs_goal

pytestmark = pytest.mark.unit


def test_last_second_windows() -> None:
    ep = np.array([0] * 6 + [1] * 5 + [2] * 3)  # success, collision, unfinished (cut by capacity)
    out = np.zeros(14, dtype=np.int8)
    out[5], out[10] = 1, 2
    r = np.array([0, 0, 1, 2, 3, 4, 0, -1, -2, -3, -4, 5, 5, 5], dtype=float)
    m = auc_collision_vs_goal(r, {"episode": ep, "outcome": out}, dt=0.25)
    assert m["mean_reward_goal_approach"] == 2.5 and m["mean_reward_before_collision"] == -2.5
    assert m["auc_collision_vs_goal"] == 1.0
    m2 = auc_collision_vs_goal(-r, {"episode": ep, "outcome": out}, dt=0.25)
    assert m2["auc_collision_vs_goal"] == 0.0


def test_the_window_is_one_second_at_the_datasets_dt() -> None:
    """At dt 0.5 s the last second is 2 steps: the rows 3 and 4 steps before the end drop out of the comparison."""
    ep = np.array([0] * 5 + [1] * 5)
    out = np.zeros(10, dtype=np.int8)
    out[4], out[9] = 1, 2
    r = np.array([-9, -9, 1, 1, 1, 9, 9, -1, -1, -1], dtype=float)
    m = auc_collision_vs_goal(r, {"episode": ep, "outcome": out}, dt=0.5)
    assert m["mean_reward_goal_approach"] == 1.0 and m["mean_reward_before_collision"] == -1.0


def test_a_dataset_without_collisions_has_no_collision_vs_goal_report() -> None:
    # The TurtleBot 4 world's behaviour data ends almost only in successes: the reward learner must still finish.
    from splc_domain.learning.metrics import collision_vs_goal_report

    ep = np.array([0] * 5 + [1] * 5)
    out = np.zeros(10, dtype=np.int8)
    out[4], out[9] = 1, 1
    r = np.arange(10, dtype=float)
    with pytest.raises(ValueError, match="positive and one negative"):
        auc_collision_vs_goal(r, {"episode": ep, "outcome": out}, dt=0.25)
    assert collision_vs_goal_report(r, {"episode": ep, "outcome": out}, dt=0.25) == {}
    out[9] = 2
    assert collision_vs_goal_report(r, {"episode": ep, "outcome": out}, dt=0.25)["auc_collision_vs_goal"] == 0.0


def test_the_episode_return_auc_sees_what_the_last_second_does_not() -> None:
    """A reward that pays the collision episode's fast start more than its end costs: the last-second AUC is perfect,
    the episode returns rank the collision above the goal (what the sliding read-out did on the Table III data)."""
    from splc_domain.learning.metrics import episode_return_report

    ep = np.array([0] * 6 + [1] * 6 + [7] * 6 + [9] * 2)  # goal, collision, goal, cut by capacity; ids need not be 0..n
    out = np.zeros(20, dtype=np.int8)
    out[5], out[11], out[17] = 1, 2, 1
    r = np.array([0, 0, 1, 1, 1, 1, 9, 9, -1, -1, -1, -1, 0, 0, 2, 2, 2, 2, 99, 99], dtype=float)
    arrays = {"episode": ep, "outcome": out}
    assert auc_collision_vs_goal(r, arrays, dt=0.25)["auc_collision_vs_goal"] == 1.0
    assert episode_return_report(r, arrays) == {"auc_episode_return": 0.0}  # returns 4 and 8 against 14; 198 is in neither
    r[6:8] = 0  # the collision episode's start no longer pays: its return -4 is below both goal episodes'
    assert episode_return_report(r, arrays) == {"auc_episode_return": 1.0}
    assert episode_return_report(r, {"episode": ep, "outcome": np.where(out == 2, 1, out)}) == {}  # no collision end
