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


def tracker_recall(distance_m: np.ndarray) -> np.ndarray:
    """The measured chance that the tracker holds a pedestrian at ``distance_m`` from the robot (interpolated)."""
    return np.interp(np.asarray(distance_m, dtype=np.float64), RECALL_DISTANCE_M, RECALL)
