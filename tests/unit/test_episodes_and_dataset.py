"""Episode scheduling, dataset ordering and Table I statistics (pure domain)."""
from __future__ import annotations

import numpy as np
import pytest

from splc_domain.dataset import check_contiguous_episodes, order_and_cut, table_one
from splc_domain.episodes import EpisodeMetrics, EpisodeScheduler

pytestmark = pytest.mark.unit


def test_seed_plans() -> None:
    s = EpisodeScheduler("train")
    assert [s.start() for _ in range(3)] == [(0, 2000), (1, 2001), (2, 2002)]
    t = EpisodeScheduler("test")
    assert t.episodes == 500 and t.seed_of(499) == 1499
    v = EpisodeScheduler("val", episodes=3)
    assert [v.start() for _ in range(4)][-1] is None
    c = EpisodeScheduler("custom", seed_start=77)
    assert c.start() == (0, 77)
    with pytest.raises(ValueError, match="seed_start"):
        EpisodeScheduler("custom")


def test_transition_budget_stops_new_episodes_but_not_running_ones() -> None:
    s = EpisodeScheduler("train", transitions=10)
    assert s.start() is not None and s.start() is not None
    s.count_step(9)
    assert s.start() is not None  # 9 < 10: one more may start
    s.count_step(1)
    assert s.start() is None and s.running == {0, 1, 2}


def test_order_and_cut_sorts_by_episode_and_truncates_mid_episode() -> None:
    ep = np.array([1, 0, 1, 0, 0, 2])
    st = np.array([0, 0, 1, 1, 2, 0], dtype=np.int32)
    arrays = {"episode": ep, "step": st, "value": np.arange(6)}
    out = order_and_cut(arrays, 4)
    assert out["episode"].tolist() == [0, 0, 0, 1] and out["step"].tolist() == [0, 1, 2, 0]
    assert out["value"].tolist() == [1, 3, 4, 0]
    with pytest.raises(ValueError, match="only 6"):
        order_and_cut(arrays, 7)


def test_holes_in_an_episode_are_rejected() -> None:
    with pytest.raises(ValueError, match="episode 0"):
        check_contiguous_episodes(np.array([0, 0, 0]), np.array([0, 2, 3]))


def test_table_one() -> None:
    outcome = np.array([0, 1, 0, 0, 2, 0, 3, 0], dtype=np.int8)  # ep0 success at step 1, ep1 collision, ep2 timeout, ep3 running
    episode = np.array([0, 0, 1, 1, 1, 2, 2, 3])
    step = np.array([0, 1, 0, 1, 2, 0, 1, 0])
    t = table_one(outcome, episode, step, 0.25)
    assert (t.episodes, t.finished) == (4, 3)
    assert t.success == pytest.approx(1 / 3) and t.collision == pytest.approx(1 / 3) and t.timeout == pytest.approx(1 / 3)
    assert t.nav_time_s == pytest.approx(0.5)


def test_episode_metrics() -> None:
    m = EpisodeMetrics(2, gamma=0.5)
    m.add(np.array([0, 1]), np.array([0, 0]), np.array([1.0, 2.0]), np.array([0.5, 0.1]), np.array([0.3, 0.1]), np.array([False, True]))
    m.add(np.array([0]), np.array([1]), np.array([1.0]), np.array([0.5]), np.array([0.2]), np.array([True]))
    s = m.summary(0)
    assert s["return"] == 2.0 and s["discounted_return"] == 1.5 and s["path_length_m"] == 1.0
    assert s["min_separation_m"] == pytest.approx(0.2) and s["danger_steps"] == 1.0
    m.reset(0)
    assert m.summary(0)["return"] == 0.0
