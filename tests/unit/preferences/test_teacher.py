"""The B-Pref-style simulated annotator and human-label parsing."""
from __future__ import annotations

import math

import numpy as np
import pytest

from splc_domain.preferences.teacher import (TeacherParams, equal_threshold, load_human_labels, myopic_weights,
                                             segment_returns, simulated_labels)

pytestmark = pytest.mark.unit


def random_rewards(seed: int, m: int = 5000, h: int = 15) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.normal(0, 1, (m, h)), rng.normal(0, 1, (m, h))


def test_myopic_weights() -> None:
    w = myopic_weights(4, 0.9)
    assert w == pytest.approx([0.9 ** 3, 0.9 ** 2, 0.9, 1.0])
    assert myopic_weights(3).tolist() == [1.0, 1.0, 1.0]
    r = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    assert segment_returns(r, 0.9) == pytest.approx([0.81, 1.0])   # later steps count more


def test_large_beta_without_mistakes_agrees_with_argmax() -> None:
    r0, r1 = random_rewards(0)
    best1 = r1.sum(axis=1) > r0.sum(axis=1)
    for beta in (1e6, math.inf):
        out = simulated_labels(r0, r1, np.random.default_rng(1), TeacherParams(beta=beta, eps_mistake=0.0,
                                                                               equal_threshold=0.0))
        assert np.array_equal(out.preferred == 1, best1)
        assert np.array_equal(out.y[:, 1], best1.astype(float))
        assert not out.flipped.any() and not out.equal.any()


def test_oracle_with_myopia_uses_weighted_returns() -> None:
    r0 = np.array([[5.0, 0.0, 0.0]])
    r1 = np.array([[0.0, 0.0, 4.6]])
    plain = simulated_labels(r0, r1, np.random.default_rng(0), TeacherParams.oracle())
    myopic = simulated_labels(r0, r1, np.random.default_rng(0), TeacherParams(beta=math.inf, gamma=0.9,
                                                                              eps_mistake=0.0, equal_threshold=0.0))
    assert plain.preferred.tolist() == [0]
    assert myopic.preferred.tolist() == [1]         # 0.81 * 5 = 4.05 < 4.6
    assert myopic.returns0 == pytest.approx([4.05])


def test_mistakes_flip_about_ten_percent() -> None:
    r0, r1 = random_rewards(2, m=20000)
    oracle = simulated_labels(r0, r1, np.random.default_rng(5), TeacherParams.oracle())
    noisy = simulated_labels(r0, r1, np.random.default_rng(5), TeacherParams(beta=math.inf, eps_mistake=0.1,
                                                                             equal_threshold=0.0))
    rate = float(np.mean(noisy.preferred != oracle.preferred))
    assert abs(rate - 0.1) < 0.01                    # sd of the rate is about 0.002
    assert np.array_equal(noisy.flipped, noisy.preferred != oracle.preferred)


def test_boltzmann_probability() -> None:
    # R1 - R0 = 1 for every pair: P(segment 1) = sigmoid(1) = 0.731
    m = 20000
    r0 = np.zeros((m, 15))
    r1 = np.zeros((m, 15))
    r1[:, -1] = 1.0
    out = simulated_labels(r0, r1, np.random.default_rng(9), TeacherParams(beta=1.0, eps_mistake=0.0,
                                                                           equal_threshold=0.0))
    assert abs(float(np.mean(out.preferred == 1)) - 1 / (1 + math.exp(-1))) < 0.015


def test_equal_threshold_gives_half() -> None:
    r0 = np.array([[1.0, 1.0], [1.0, 1.0], [3.0, 0.0]])
    r1 = np.array([[1.0, 1.05], [4.0, 4.0], [0.0, 2.95]])
    out = simulated_labels(r0, r1, np.random.default_rng(0), TeacherParams(equal_threshold=0.1, eps_mistake=1.0))
    assert out.equal.tolist() == [True, False, True]
    assert out.preferred.tolist()[0] == -1 and out.preferred.tolist()[2] == -1
    assert out.y[0].tolist() == [0.5, 0.5] and out.y[2].tolist() == [0.5, 0.5]
    assert not out.flipped[0] and out.flipped[1]      # equal overrides the mistake
    assert out.threshold == 0.1


def test_default_threshold_is_a_fraction_of_mean_absolute_return() -> None:
    r0 = np.array([[2.0], [-4.0]])
    r1 = np.array([[2.1], [6.0]])
    out = simulated_labels(r0, r1, np.random.default_rng(0))
    assert out.threshold == pytest.approx(0.1 * (2 + 4 + 2.1 + 6) / 4)
    assert out.equal.tolist() == [True, False]
    assert equal_threshold([1.0, -3.0], 0.5) == 1.0


def test_deterministic_given_generator_and_labels_valid() -> None:
    r0, r1 = random_rewards(4, m=300)
    a = simulated_labels(r0, r1, np.random.default_rng(3))
    b = simulated_labels(r0, r1, np.random.default_rng(3))
    assert np.array_equal(a.y, b.y)
    assert np.allclose(a.y.sum(axis=1), 1.0)
    assert set(np.unique(a.y).tolist()) <= {0.0, 0.5, 1.0}


def test_teacher_validation() -> None:
    with pytest.raises(ValueError):
        TeacherParams(beta=0.0)
    with pytest.raises(ValueError):
        TeacherParams(gamma=1.5)
    with pytest.raises(ValueError):
        TeacherParams(eps_mistake=-0.1)
    with pytest.raises(ValueError):
        simulated_labels(np.zeros((2, 3)), np.zeros((2, 4)), np.random.default_rng(0))


def test_load_human_labels() -> None:
    rows = [0, 1, -1, "equal", " 1 ", np.int64(0), 1.0, {"label": -1}]
    y = load_human_labels(rows, expected=8)
    assert y.tolist() == [[1, 0], [0, 1], [0.5, 0.5], [0.5, 0.5], [0, 1], [1, 0], [0, 1], [0.5, 0.5]]
    soft = load_human_labels([0.25, "0.5"], allow_soft=True)
    assert soft.tolist() == [[0.75, 0.25], [0.5, 0.5]]
    assert load_human_labels([]).shape == (0, 2)


@pytest.mark.parametrize("bad", [2, 0.5, "left", True, None, float("nan"), {"other": 0}])
def test_load_human_labels_rejects(bad: object) -> None:
    with pytest.raises(ValueError, match="row 1"):
        load_human_labels([0, bad])


def test_load_human_labels_count() -> None:
    with pytest.raises(ValueError, match="expected 3"):
        load_human_labels([0, 1], expected=3)


def test_hpr_pipeline_from_transition_arrays() -> None:
    """HR rewards per transition -> segment windows -> simulated labels."""
    from splc_domain.preferences.handcrafted import handcrafted_rewards
    from splc_domain.preferences.segments import EpisodeTable, gather, sample_uniform_pairs

    rng = np.random.default_rng(0)
    lengths = [30, 40, 25, 50]
    episode = np.repeat(np.arange(4), lengths)
    n = episode.shape[0]
    collision = np.zeros(n, dtype=bool)
    collision[np.cumsum(lengths)[1] - 1] = True
    after = rng.uniform(1, 8, n)
    before = np.concatenate([[8.0], after[:-1]])
    hr = handcrafted_rewards(before, after, rng.uniform(0, 2, n), collision, np.zeros(n, bool), np.zeros(n, bool))
    pairs = sample_uniform_pairs(EpisodeTable.from_arrays(episode, collision), rng, 50, collision_end_prob=1.0)
    w0, w1 = gather(hr, pairs.start0, pairs.length), gather(hr, pairs.start1, pairs.length)
    out = simulated_labels(w0, w1, np.random.default_rng(1), TeacherParams.oracle())
    assert out.y.shape == (50, 2)
    ended1 = pairs.episode1 == 1  # collided episode, last window: -5 at its last step
    assert ended1.any() and np.all(w1[ended1, -1] == -5.0)
    assert np.allclose(out.returns1, w1.sum(axis=1))
    assert np.array_equal(out.preferred == 1, out.returns1 > out.returns0)
