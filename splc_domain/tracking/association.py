"""Global nearest-neighbour association with a Mahalanobis gate.

For track ``i`` with predicted position covariance ``P_i`` and observation
``j`` with noise ``R_j``, the innovation covariance is ``S_ij = P_i + R_j``
(H picks the position) and the squared Mahalanobis distance
``d2_ij = y^T S_ij^-1 y`` with ``y = z_j - x_i``. The assignment minimises the
sum of ``d2 + ln det S`` (the Gaussian negative log-likelihood up to a
constant): without the log term a vague observation (a single leg, large
``R``) would look closer than a precise one at the same offset.

``scipy.optimize.linear_sum_assignment`` rejects rows that are all ``inf``,
so gated pairs get a large finite cost and are dropped after solving.
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

#: Cost of a gated-out pair: larger than any sum of admissible costs.
GATED_COST = 1.0e9


def mahalanobis_sq(pred_xy: np.ndarray, pred_cov: np.ndarray, obs_xy: np.ndarray, obs_var: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Squared Mahalanobis distances (T,O) and ln det S (T,O).

    ``pred_xy`` (T,2) and ``pred_cov`` (T,2,2) are the tracks' predicted
    positions and position covariances; ``obs_xy`` (O,2) the observations and
    ``obs_var`` (O,) their isotropic variances.
    """
    y = obs_xy[None, :, :] - pred_xy[:, None, :]  # (T,O,2)
    a = pred_cov[:, None, 0, 0] + obs_var[None, :]
    d = pred_cov[:, None, 1, 1] + obs_var[None, :]
    b = np.broadcast_to(pred_cov[:, None, 0, 1], a.shape)
    det = a * d - b * b  # > 0: P is PSD and R is positive definite
    # Closed-form 2x2 inverse: S^-1 = [[d, -b], [-b, a]] / det.
    d2 = (d * y[..., 0] ** 2 - 2.0 * b * y[..., 0] * y[..., 1] + a * y[..., 1] ** 2) / det
    return d2, np.log(det)


def associate(
    d2: np.ndarray, log_det: np.ndarray, gate_chi2: float, allowed: np.ndarray | None = None
) -> tuple[list[tuple[int, int]], list[int], list[int]]:
    """GNN assignment on ``d2`` (T,O): (matched (track, obs) pairs, unmatched tracks, unmatched obs).

    A pair is admissible when ``d2 <= gate_chi2`` and ``allowed`` (T,O) is
    True there (e.g. a Euclidean distance cap).
    """
    n_t, n_o = d2.shape
    if n_t == 0 or n_o == 0:
        return [], list(range(n_t)), list(range(n_o))
    ok = d2 <= gate_chi2
    if allowed is not None:
        ok &= allowed
    cost = np.where(ok, d2 + log_det, GATED_COST)
    rows, cols = linear_sum_assignment(cost)
    keep = ok[rows, cols]
    matches = list(zip(rows[keep].tolist(), cols[keep].tolist()))
    used_t = set(rows[keep].tolist())
    used_o = set(cols[keep].tolist())
    return matches, [i for i in range(n_t) if i not in used_t], [j for j in range(n_o) if j not in used_o]
