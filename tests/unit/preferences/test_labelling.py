"""The labelling job on a synthetic dataset: same pairs for every method, sane labels."""
from __future__ import annotations

import numpy as np
import pytest

from splc_domain.preferences.labelling import LabelRequest, agreement, hr_rewards, label, sample_pairs

pytestmark = pytest.mark.unit
DT = 0.25  # the synthetic dataset's seconds per step (the reference world's)


def synthetic_dataset(episodes: int = 60, length: int = 30, seed: int = 0) -> dict[str, np.ndarray]:
    """Straight-line episodes toward (0, 4); every third one ends in a collision."""
    rng = np.random.default_rng(seed)
    rows = []
    for e in range(episodes):
        speed = rng.uniform(0.05, 0.3)
        y = -4 + speed * np.arange(length + 1)
        outcome = np.zeros(length, dtype=np.int8)
        outcome[-1] = 2 if e % 3 == 0 else 3
        danger = rng.random(length) < (0.4 if e % 2 else 0.05)
        danger[-1] = False
        for t in range(length):
            rows.append((e, t, outcome[t], danger[t], y[t], y[t + 1]))
    ep, st, out, dan, y0, y1 = map(np.array, zip(*rows))
    n = ep.size
    pos = np.stack([np.zeros(n), y0], 1).astype(np.float32)
    nxt = np.stack([np.zeros(n), y1], 1).astype(np.float32)
    goal = np.tile(np.float32([0, 4]), (n, 1))
    return {"episode": ep.astype(np.int64), "step": st.astype(np.int32), "outcome": out.astype(np.int8), "danger": dan,
            "dmin": np.where(dan, 0.1, 1.0).astype(np.float32), "goal_dist": np.linalg.norm(nxt - goal, axis=1).astype(np.float32),
            "robot_pos": pos, "next_robot_pos": nxt, "robot_goal": goal}


def test_splc_and_hpr_label_the_same_pairs() -> None:
    arrays = synthetic_dataset()
    a = label(arrays, LabelRequest("splc", 10), DT)
    b = label(arrays, LabelRequest("hpr", 10), DT)
    assert np.array_equal(a.pairs.starts(0), b.pairs.starts(0)) and np.array_equal(a.pairs.starts(1), b.pairs.starts(1))
    assert np.allclose(a.y.sum(axis=1), 1) and np.allclose(b.y.sum(axis=1), 1)
    assert a.stats["queries"] == 10 and sum(v for k, v in a.stats.items() if k.startswith("branch/")) == 10


def test_reference_pairs_come_from_episodes_5k_and_5k_plus_1() -> None:
    pairs = sample_pairs(synthetic_dataset(), LabelRequest("splc", 12))
    assert (pairs.episode0 % 5 == 0).all() and (pairs.episode1 == pairs.episode0 + 1).all()


def test_too_few_episodes_is_a_clear_error() -> None:
    with pytest.raises(ValueError, match="only 12 pairs"):
        sample_pairs(synthetic_dataset(), LabelRequest("splc", 13))


def test_faster_progress_is_preferred_without_collisions() -> None:
    arrays = synthetic_dataset()
    q = label(arrays, LabelRequest("splc", 12), DT)
    decided = [i for i, b in enumerate(q.branch) if b == "progress"]
    assert decided
    for i in decided:
        p0, p1 = q.features["progress0"][i], q.features["progress1"][i]
        assert (q.y[i, 0] > 0.5) == (p0 > p1) or abs(q.alpha[i]) > 0.0


def test_hr_rewards_follow_mun_et_al() -> None:
    arrays = synthetic_dataset(episodes=3)
    r = hr_rewards(arrays, DT)
    ends = np.flatnonzero(arrays["outcome"] != 0)
    assert r[ends[0]] == -5.0  # episode 0 collides
    running = (arrays["outcome"] == 0) & ~arrays["danger"]
    progress = 2 * (np.r_[np.nan, arrays["goal_dist"][:-1]] - arrays["goal_dist"])
    first = arrays["step"] == 0
    ok = running & ~first
    assert np.allclose(r[ok], progress[ok], atol=1e-5)


def test_agreement() -> None:
    a = np.array([[0.9, 0.1], [0.3, 0.7], [0.5, 0.5], [0.7, 0.3]])
    b = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 0.0]])
    assert agreement(a, b) == pytest.approx(2 / 3)
