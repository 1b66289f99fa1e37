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
    m = auc_collision_vs_goal(r, {"episode": ep, "outcome": out})
    assert m["mean_reward_goal_approach"] == 2.5 and m["mean_reward_before_collision"] == -2.5
    assert m["auc_collision_vs_goal"] == 1.0
    m2 = auc_collision_vs_goal(-r, {"episode": ep, "outcome": out})
    assert m2["auc_collision_vs_goal"] == 0.0
