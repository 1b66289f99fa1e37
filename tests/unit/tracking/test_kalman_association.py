"""Kalman filter sanity and the gated GNN association."""
from __future__ import annotations

import numpy as np
import pytest

from splc_domain.tracking import GATED_COST, associate, mahalanobis_sq
from splc_domain.tracking import kalman

pytestmark = pytest.mark.unit


def test_process_noise_is_in_x_y_vx_vy_order() -> None:
    q = kalman.process_noise(0.25, 1.0)
    # Position-velocity coupling sits at (x, vx) = (0, 2) and (y, vy) = (1, 3); x and y are independent.
    assert q[0, 2] == pytest.approx(0.25**3 / 2) and q[1, 3] == pytest.approx(0.25**3 / 2)
    assert q[0, 1] == 0.0 and q[0, 3] == 0.0
    assert q[2, 2] == pytest.approx(0.25**2)
    assert np.all(kalman.process_noise(0.0, 1.0) == 0.0)


def test_constant_velocity_prediction_and_growing_uncertainty() -> None:
    kf = kalman.new_filter(np.array([1.0, 2.0]), 0.05, 1.0)
    kf.x[2:] = [1.0, -0.5]
    p0 = kf.P.copy()
    kalman.predict(kf, 0.5, 0.5)
    np.testing.assert_allclose(kf.x, [1.5, 1.75, 1.0, -0.5])
    assert np.all(np.diag(kf.P) > np.diag(p0))
    assert kalman.position_std_max(kf) == pytest.approx(np.sqrt(np.linalg.eigvalsh(kf.P[:2, :2])[-1]))


def test_updates_converge_to_the_true_velocity() -> None:
    rng = np.random.default_rng(0)
    kf = kalman.new_filter(np.array([0.0, 0.0]), 0.05, 1.0)
    truth_v = np.array([0.8, -0.4])
    for k in range(1, 21):
        kalman.predict(kf, 0.25, 0.5)
        kalman.update(kf, truth_v * 0.25 * k + rng.normal(0, 0.03, 2), 0.05)
    np.testing.assert_allclose(kf.x[2:], truth_v, atol=0.1)
    np.testing.assert_allclose(kf.x[:2], truth_v * 5.0, atol=0.05)
    assert kalman.position_std_max(kf) < 0.05


def test_mahalanobis_matches_the_direct_formula() -> None:
    pred = np.array([[0.0, 0.0], [2.0, 1.0]])
    cov = np.array([[[0.04, 0.01], [0.01, 0.09]], [[0.1, 0.0], [0.0, 0.1]]])
    obs = np.array([[0.3, -0.2], [2.0, 1.5], [5.0, 5.0]])
    var = np.array([0.01, 0.0025, 0.04])
    d2, log_det = mahalanobis_sq(pred, cov, obs, var)
    for i in range(2):
        for j in range(3):
            s = cov[i] + np.eye(2) * var[j]
            y = obs[j] - pred[i]
            assert d2[i, j] == pytest.approx(y @ np.linalg.solve(s, y))
            assert log_det[i, j] == pytest.approx(np.log(np.linalg.det(s)))


def test_association_gates_out_far_pairs_even_when_all_are_far() -> None:
    d2 = np.array([[1.0, 50.0], [60.0, 2.0], [70.0, 80.0]])  # the third track sees nothing near
    matches, lost, new = associate(d2, np.zeros_like(d2), 9.21)
    assert sorted(matches) == [(0, 0), (1, 1)] and lost == [2] and new == []
    # A row of only gated pairs (all "inf") must not break the solver.
    matches, lost, new = associate(np.full((2, 3), np.inf), np.zeros((2, 3)), 9.21)
    assert matches == [] and lost == [0, 1] and new == [0, 1, 2]
    assert GATED_COST > 1e6


def test_association_is_global_not_greedy() -> None:
    # Greedy would give obs 0 to track 0 (d2 1) and leave track 1 nothing admissible.
    d2 = np.array([[1.0, 3.0], [2.0, 100.0]])
    matches, _, _ = associate(d2, np.zeros_like(d2), 9.21)
    assert sorted(matches) == [(0, 1), (1, 0)]


def test_the_log_det_term_prefers_the_precise_observation() -> None:
    # Same offset from the track: the precise pair observation beats the vague single leg.
    pred, cov = np.zeros((1, 2)), np.eye(2)[None] * 0.01
    obs = np.array([[0.1, 0.0], [-0.1, 0.0]])
    d2, log_det = mahalanobis_sq(pred, cov, obs, np.array([0.0036, 0.0576]))
    assert d2[0, 1] < d2[0, 0]  # by Mahalanobis alone the vague one looks closer
    assert associate(d2, log_det, 11.8)[0] == [(0, 0)]
