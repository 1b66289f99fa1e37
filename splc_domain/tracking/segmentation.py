"""Scan -> points -> clusters by jump-distance segmentation.

A scan follows ``sensor_msgs/LaserScan``: beam ``i`` points at
``angle_min + i * angle_increment`` in the sensor (here robot) frame, x forward,
y left. Readings that are not finite or lie outside ``[range_min, range_max]``
are dropped before clustering, so an inf never becomes a point.

Clusters are runs of consecutive valid beams; a run breaks where two
consecutive points are more than ``jump_distance`` apart (Euclidean, which is
what separates a leg from the wall behind it) or where more than
``max_beam_gap`` invalid beams separate them. On a full 360 deg scan the last
beam neighbours the first, so a cluster straddling the seam is joined.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class ScanPoints:
    """Valid readings of one scan: ``beams`` (n,) beam indices, ascending; ``xy`` (n,2) in the scan frame."""

    beams: np.ndarray
    xy: np.ndarray
    num_beams: int
    full_circle: bool


def scan_to_points(
    ranges: np.ndarray, angle_min: float, angle_increment: float, range_min: float, range_max: float
) -> ScanPoints:
    """Valid readings of ``ranges`` as points in the scan frame."""
    r = np.asarray(ranges, dtype=float).reshape(-1)
    if not (math.isfinite(angle_min) and math.isfinite(angle_increment) and angle_increment != 0.0):
        raise ValueError(f"angle_increment must be finite and non-zero, got {angle_increment!r}")
    ok = np.isfinite(r) & (r >= range_min) & (r <= range_max)
    beams = np.flatnonzero(ok)
    angles = angle_min + beams * angle_increment
    rr = r[beams]
    xy = np.stack([rr * np.cos(angles), rr * np.sin(angles)], axis=1)
    # The seam is real only if the beams cover the circle to within half a beam.
    full = abs(abs(len(r) * angle_increment) - 2.0 * math.pi) < 0.5 * abs(angle_increment)
    return ScanPoints(beams, xy, len(r), full)


@dataclass(frozen=True, slots=True)
class Clusters:
    """Clusters as contiguous runs of ``order`` (indices into the scan's points).

    ``order`` is the points' scan order, rotated so that a cluster wrapping
    across the last/first beam is contiguous; cluster ``k`` is
    ``order[starts[k] : starts[k] + counts[k]]``. Runs keep the scan order,
    so consecutive points of a cluster are spatial neighbours.
    """

    order: np.ndarray
    starts: np.ndarray
    counts: np.ndarray

    def indices(self) -> list[np.ndarray]:
        """Each cluster's point indices, as a list of arrays."""
        return [self.order[s : s + c] for s, c in zip(self.starts.tolist(), self.counts.tolist())]


def cluster_runs(points: ScanPoints, jump_distance: float, max_beam_gap: int) -> Clusters:
    """Jump-distance segmentation of ``points`` (vectorised; see the module docstring)."""
    n = len(points.beams)
    empty = np.zeros(0, dtype=np.int64)
    if n == 0:
        return Clusters(empty, empty, empty)
    xy, beams = points.xy, points.beams
    d = np.diff(xy, axis=0)
    step = np.sqrt((d * d).sum(axis=1))
    skipped = np.diff(beams) - 1
    breaks = np.flatnonzero((step > jump_distance) | (skipped > max_beam_gap)) + 1  # first index of a new run
    order = np.arange(n)
    joined = False
    if points.full_circle and n > 1 and len(breaks):
        seam_gap = int(beams[0] + points.num_beams - beams[-1] - 1)
        seam = xy[0] - xy[-1]
        joined = float(np.sqrt(seam @ seam)) <= jump_distance and seam_gap <= max_beam_gap
    if joined:
        # Rotate so the last run comes first and continues into the first run.
        last = int(breaks[-1])
        order = np.concatenate([np.arange(last, n), np.arange(0, last)])
        starts = np.concatenate([[0], breaks[:-1] + (n - last)])
    else:
        starts = np.concatenate([[0], breaks])
    counts = np.diff(np.append(starts, n))
    return Clusters(order, starts.astype(np.int64), counts.astype(np.int64))


def segment(points: ScanPoints, jump_distance: float, max_beam_gap: int) -> list[np.ndarray]:
    """Clusters of ``points`` as a list of point-index arrays, each in scan order.

    A cluster that wraps across the last/first beam lists its points from the
    end of the scan first. A scan whose every point is one closed ring (the
    robot inside a round room) is one cluster.
    """
    return cluster_runs(points, jump_distance, max_beam_gap).indices()
