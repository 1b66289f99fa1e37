"""What the leg tracker does to the policy's observation, measured, for training policies that expect it.

The figures come from the evaluator's tracker path on the reference world (500 test cases, the quick
pipeline's policy, session 8): ``splc evaluate POLICY --perception tracker --json``, keys
``tracking_recall_by_distance``, ``tracking_position_rmse_m`` and ``tracking_velocity_rmse_mps``
(docs/robot.md). Recall falls with distance because at 1 degree per beam a 0.12 m leg gets fewer than
the detector's 2 points beyond about 3.5 m.
"""
from __future__ import annotations

import numpy as np

RECALL_DISTANCE_M = np.array([0.75, 1.25, 1.75, 2.25, 2.75, 3.25, 3.75, 4.25, 4.75, 5.25, 5.75, 6.25, 6.75, 7.25,
                              7.75, 8.25])
"""Centres of the 0.5 m robot-distance bins of the measurement (the first bin, 0-1 m, had no pedestrians
below 0.5 m)."""
RECALL = np.array([0.992, 0.988, 0.990, 0.985, 0.978, 0.965, 0.946, 0.892, 0.782, 0.627, 0.476, 0.406, 0.324,
                   0.217, 0.054, 0.0])
"""Share of the true pedestrians with a confirmed track within 0.5 m, per bin (beyond 8 m: none seen)."""
POSITION_RMSE_M = 0.032
"""2-D position error of the tracks, m."""
VELOCITY_RMSE_MPS = 0.084
"""2-D velocity error of the tracks, m/s."""

DEGRADED_RECALL = np.array([0.984, 0.982, 0.989, 0.982, 0.968, 0.946, 0.903, 0.817, 0.690, 0.552, 0.447, 0.341, 0.298,
                            0.170, 0.039, 0.0])
"""``RECALL`` with a degraded LiDAR (0.03 m range noise instead of 0.01, 10% of beams dropped: ``splc evaluate POLICY
--perception tracker --lidar-noise 0.03 --lidar-dropout 0.1``), same bins (reference world, 500 test cases, the quick
pipeline's policy trained for the tracker, session 14)."""
DEGRADED_POSITION_RMSE_M = 0.048
"""``POSITION_RMSE_M`` with the degraded sensor (same run)."""
DEGRADED_VELOCITY_RMSE_MPS = 0.107
"""``VELOCITY_RMSE_MPS`` with the degraded sensor (same run)."""


def tracker_recall(distance_m: np.ndarray, degradation: float | np.ndarray = 0.0) -> np.ndarray:
    """The measured chance that the tracker holds a pedestrian at ``distance_m`` from the robot (interpolated);
    ``degradation`` (broadcast with the distances) goes from the default sensor (0) to the degraded one (1)."""
    d = np.asarray(distance_m, dtype=np.float64)
    nominal = np.interp(d, RECALL_DISTANCE_M, RECALL)
    q = np.asarray(degradation, dtype=np.float64)
    if not q.any():
        return nominal
    return nominal + q * (np.interp(d, RECALL_DISTANCE_M, DEGRADED_RECALL) - nominal)


def track_errors(degradation: float | np.ndarray = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(position, velocity) RMSE of the tracks, m and m/s, from the default sensor (0) to the degraded one (1)."""
    q = np.asarray(degradation, dtype=np.float64)
    return (POSITION_RMSE_M + q * (DEGRADED_POSITION_RMSE_M - POSITION_RMSE_M),
            VELOCITY_RMSE_MPS + q * (DEGRADED_VELOCITY_RMSE_MPS - VELOCITY_RMSE_MPS))
