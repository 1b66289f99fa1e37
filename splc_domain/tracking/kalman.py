"""Constant-velocity Kalman filter of one person, state [x, y, vx, vy] in odom.

Built on filterpy's ``KalmanFilter``. The process noise is filterpy's
piecewise white-noise acceleration model, ``Q_discrete_white_noise``, which
orders its blocks [x, vx, y, vy] unless ``order_by_dim=False``: that gives
the [x, y, vx, vy] order used here. Scans need not be evenly spaced, so F and
Q follow each scan's dt (cached, since at a steady scan rate dt recurs).
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter

#: Observation model: a person observation is a position.
H = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])


def transition(dt: float) -> np.ndarray:
    """F for [x, y, vx, vy] over ``dt`` seconds."""
    f = np.eye(4)
    f[0, 2] = f[1, 3] = dt
    return f


def process_noise(dt: float, accel_std: float) -> np.ndarray:
    """Q over ``dt`` for a piecewise-constant white acceleration of std ``accel_std`` (m/s^2).

    filterpy's model: the acceleration is constant within a step and
    independent between steps, Q = [[dt^4/4, dt^3/2], [dt^3/2, dt^2]] * var
    per axis; ``order_by_dim=False`` lays the axes out as [x, y, vx, vy].
    """
    if dt <= 0.0:
        return np.zeros((4, 4))
    return Q_discrete_white_noise(dim=2, dt=dt, var=accel_std**2, block_size=2, order_by_dim=False)


def new_filter(position: np.ndarray, position_std: float, velocity_std: float) -> KalmanFilter:
    """A filter at ``position`` (2,), velocity 0 with std ``velocity_std`` (walkers move either way)."""
    kf = KalmanFilter(dim_x=4, dim_z=2)
    kf.x = np.array([position[0], position[1], 0.0, 0.0])
    kf.P = np.diag([position_std**2, position_std**2, velocity_std**2, velocity_std**2])
    kf.H = H.copy()
    kf.R = np.eye(2) * position_std**2
    kf.inv = _inv2  # filterpy's documented hook; S is always 2x2 here
    return kf


def _inv2(s: np.ndarray) -> np.ndarray:
    """Closed-form inverse of a 2x2 matrix: np.linalg.inv costs ~10x more at this size."""
    a, b, c, d = s[0, 0], s[0, 1], s[1, 0], s[1, 1]
    det = a * d - b * c
    return np.array([[d, -b], [-c, a]]) / det


def predict(kf: KalmanFilter, dt: float, accel_std: float) -> None:
    """Propagate ``kf`` by ``dt`` seconds (nothing when dt == 0)."""
    if dt > 0.0:
        f, q = _model(dt, accel_std)
        kf.predict(F=f, Q=q)


@lru_cache(maxsize=32)
def _model(dt: float, accel_std: float) -> tuple[np.ndarray, np.ndarray]:
    # At a steady scan rate the same dt recurs, so (F, Q) for it is built
    # once: Q_discrete_white_noise alone costs more than the rest of a predict.
    # Read-only, because every filter of the tracker shares them.
    f, q = transition(dt), process_noise(dt, accel_std)
    f.flags.writeable = False
    q.flags.writeable = False
    return f, q


def update(kf: KalmanFilter, z: np.ndarray, std: float) -> None:
    """Correct ``kf`` with position ``z`` (2,) of isotropic std ``std``."""
    kf.update(np.asarray(z, dtype=float), R=_isotropic(std))


@lru_cache(maxsize=16)
def _isotropic(std: float) -> np.ndarray:
    r = np.eye(2) * std**2
    r.flags.writeable = False
    return r


def position_std_max(kf: KalmanFilter) -> float:
    """Square root of the largest eigenvalue of the position covariance (closed form for 2x2)."""
    a, b, d = kf.P[0, 0], kf.P[0, 1], kf.P[1, 1]
    half_tr = (a + d) / 2.0
    return math.sqrt(max(half_tr + math.sqrt(max(half_tr * half_tr - (a * d - b * b), 0.0)), 0.0))


def position_covariances(filters: list[KalmanFilter]) -> np.ndarray:
    """(T,2,2) position blocks of the filters' covariances (H P H^T)."""
    if not filters:
        return np.zeros((0, 2, 2))
    return np.stack([kf.P[:2, :2] for kf in filters])
