"""The HR reward of Mun et al. on hand-built transitions, one per branch."""
from __future__ import annotations

import numpy as np
import pytest

from splc_domain.preferences.handcrafted import HRBranch, HRParams, handcrafted_branches, handcrafted_rewards

pytestmark = pytest.mark.unit

INF = np.inf


def rewards(before, after, dmin, collision, success, timeout, **kw):  # type: ignore[no-untyped-def]
    return handcrafted_rewards(np.asarray(before, float), np.asarray(after, float), np.asarray(dmin, float),
                               np.asarray(collision, bool), np.asarray(success, bool), np.asarray(timeout, bool), **kw)


def test_every_branch() -> None:
    #            timeout  collision goal   discomfort progress  progress(backwards)
    before = [5.0, 5.0, 0.4, 3.0, 3.0, 3.0]
    after = [4.8, 4.8, 0.2, 2.8, 2.75, 3.1]
    dmin = [0.1, -0.1, 0.1, 0.05, 0.3, INF]
    collision = [1, 1, 0, 0, 0, 0]
    success = [0, 0, 1, 0, 0, 0]
    timeout = [1, 0, 0, 0, 0, 0]
    r = rewards(before, after, dmin, collision, success, timeout)
    assert r[0] == 0.0                                   # timeout beats collision
    assert r[1] == -5.0
    assert r[2] == 10.0                                  # goal beats discomfort
    assert r[3] == pytest.approx((0.05 - 0.25) * 10 * 0.25)
    assert r[4] == pytest.approx(2 * 0.25)               # 0.3 m is not discomfort
    assert r[5] == pytest.approx(2 * -0.1)
    b = handcrafted_branches(dmin, collision, success, timeout)
    assert b.tolist() == [HRBranch.TIMEOUT, HRBranch.COLLISION, HRBranch.GOAL, HRBranch.DISCOMFORT,
                          HRBranch.PROGRESS, HRBranch.PROGRESS]


def test_discomfort_boundary_and_floor() -> None:
    r = rewards([1, 1, 1], [1, 1, 1], [0.25, 0.0, 0.2499], [0, 0, 0], [0, 0, 0], [0, 0, 0])
    assert r[0] == 0.0                                   # d_min = 0.25 is not < 0.25
    assert r[1] == pytest.approx(-0.625)
    assert r[2] == pytest.approx(-0.0001 * 2.5)


def test_timeout_reward_option() -> None:
    r = rewards([1], [1], [INF], [0], [0], [1], params=HRParams(timeout_reward=-1.0))
    assert r.tolist() == [-1.0]


def test_unicycle_terms() -> None:
    actions = np.array([[0.5, 0.5], [-0.4, 0.0], [0.5, 1.0]])
    r = rewards([3, 3, 3], [2.9, 3.0, 3.0], [INF, INF, INF], [0, 0, 1], [0, 0, 0], [0, 0, 0],
                params=HRParams(unicycle=True), actions=actions)
    assert r[0] == pytest.approx(2 * 0.1 - 2 * 0.25)
    assert r[1] == pytest.approx(0.0 - 2 * 0.4)
    assert r[2] == pytest.approx(-5.0 - 2 * 1.0)      # added to terminal branches too
    with pytest.raises(ValueError):
        rewards([1], [1], [INF], [0], [0], [0], params=HRParams(unicycle=True))


def test_pas_potential_only_updates_on_progress_steps() -> None:
    # one episode: progress, discomfort, discomfort, progress; then a new episode
    before = [5.0, 4.5, 4.0, 3.5, 9.0, 8.0]
    after = [4.5, 4.0, 3.5, 3.0, 8.0, 7.5]
    dmin = [INF, 0.1, 0.1, INF, 0.1, INF]
    z = [0] * 6
    per_step = rewards(before, after, dmin, z, z, z)
    pas = rewards(before, after, dmin, z, z, z, params=HRParams(potential="pas"), episode=[0, 0, 0, 0, 1, 1])
    assert per_step[3] == pytest.approx(2 * 0.5)
    assert pas[3] == pytest.approx(2 * (4.5 - 3.0))   # collects the progress made during discomfort
    assert pas[5] == pytest.approx(2 * (9.0 - 7.5))   # potential reset to the new episode's initial distance
    assert pas[0] == per_step[0] and pas[1] == per_step[1]
    with pytest.raises(ValueError):
        rewards(before, after, dmin, z, z, z, params=HRParams(potential="pas"))


def test_all_progress_steps_agree_between_modes() -> None:
    rng = np.random.default_rng(0)
    after = rng.uniform(0, 8, 50)
    before = np.concatenate([[8.0], after[:-1]])
    z = np.zeros(50)
    a = rewards(before, after, np.full(50, INF), z, z, z)
    b = rewards(before, after, np.full(50, INF), z, z, z, params=HRParams(potential="pas"), episode=np.zeros(50))
    assert np.allclose(a, b) and np.allclose(a, 2 * (before - after))


def test_validation() -> None:
    with pytest.raises(ValueError, match="NaN"):
        rewards([1], [1], [np.nan], [0], [0], [0])
    with pytest.raises(ValueError):
        rewards([1, 2], [1], [1], [0], [0], [0])
    with pytest.raises(ValueError):
        HRParams(potential="other")
    with pytest.raises(ValueError):
        HRParams(dt=0.0)
