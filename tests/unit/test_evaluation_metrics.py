"""Evaluation metrics on hand-built traces."""
from __future__ import annotations

import numpy as np
import pytest

from splc_domain.evaluation import EpisodeTrace, jerk, summarize

pytestmark = pytest.mark.unit


def trace(outcome: int, n: int, danger_at: tuple[int, ...] = (), speed: float = 0.25) -> EpisodeTrace:
    t = EpisodeTrace(seed=0)
    for k in range(n):
        t.add_step(np.array([0, k * speed]), np.array([0, (k + 1) * speed]), 0.1 if k in danger_at else 1.0,
                   k in danger_at, 1.0 if (k == n - 1 and outcome == 1) else 0.0, outcome if k == n - 1 else 0)
    return t


def test_rates_times_paths_and_discomfort() -> None:
    m = summarize([trace(1, 40), trace(1, 20, (3, 4)), trace(2, 10), trace(3, 30)], dt=0.25)
    assert (m["success"], m["collision"], m["timeout"]) == (0.5, 0.25, 0.25)
    assert m["nav_time_s"] == pytest.approx((40 + 20) / 2 * 0.25)
    assert m["path_length_m"] == pytest.approx((40 + 20) / 2 * 0.25)
    assert m["discomfort"] == pytest.approx(2 / 100)
    assert m["danger_separation_m"] == pytest.approx(0.1)
    assert m["min_separation_m"] == pytest.approx((1.0 + 0.1 + 1.0 + 1.0) / 4)


def test_jerk_is_zero_on_constant_velocity_and_positive_on_a_kick() -> None:
    straight = np.stack([np.zeros(10), np.arange(10) * 0.25], 1)
    assert np.allclose(jerk(straight, 0.25), 0)
    kicked = straight.copy()
    kicked[5:, 0] += 0.1
    assert jerk(kicked, 0.25).max() > 1.0
    assert jerk(straight[:4], 0.25).size == 0
