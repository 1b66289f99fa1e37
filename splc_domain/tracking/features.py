"""Per-cluster features and the leg / two-leg-blob / reject decision.

leg_tracker (Leigh et al. 2015) feeds ~15 features to a random forest trained
on 0.33 deg scanners. At the RPLIDAR A1's 1 deg a leg at 2-3 m has only 2-4
points, too few for a learnt shape model, so this is a hand-set rule on the
features that stay meaningful at that density:

* point count (noise vs. furniture),
* width, the distance between the cluster's first and last point in scan
  order (the strongest cue: legs are 0.1-0.15 m, two legs side by side
  0.25-0.35 m, walls longer),
* for clusters with enough points (close range) the shape: the RMS distance
  from the best line relative to the width (``line_ratio``: a flat wall piece
  of 0.3 m is ~0.03, a leg's visible arc ~0.06-0.13), and the radius of an algebraic (Kasa)
  circle fit whose centre must lie behind the points as seen from the sensor
  (a leg is convex towards the scanner).

At 0.01 m range noise a 0.1-0.2 m straight piece looks as curved as a leg,
so the shape tests mostly guard the two-leg-blob class against wall pieces;
size is what separates legs from walls at this resolution.

Everything is computed for all clusters at once with ``np.add.reduceat``
over the contiguous runs of :class:`~splc_domain.tracking.segmentation.Clusters`:
a scan has 10-30 clusters and per-cluster numpy calls would cost more than
the whole tracker budget. Thresholds are fields of
:class:`~splc_domain.tracking.config.TrackerConfig`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import TrackerConfig

REJECT, LEG, BLOB = 0, 1, 2  # classes returned by classify (BLOB: two legs in one cluster)


@dataclass(frozen=True, slots=True)
class ClusterFeatures:
    """Features of K clusters, scan frame, metres; every field has length K."""

    count: np.ndarray  # points
    centroid: np.ndarray  # (K,2)
    width: np.ndarray  # first-to-last point distance
    line_ratio: np.ndarray  # RMS distance from the best line / width (nan below 3 points)
    fit_radius: np.ndarray  # circle-fit radius (nan below shape_min_points; inf when collinear)
    convex: np.ndarray  # fitted centre farther from the sensor than the centroid (True when not fitted)


def cluster_features(xy: np.ndarray, starts: np.ndarray, counts: np.ndarray, shape_min_points: int) -> ClusterFeatures:
    """Features of the clusters ``xy[s : s + c]`` for each (start, count); ``xy`` in cluster order."""
    k = len(starts)
    if k == 0:
        z = np.zeros(0)
        return ClusterFeatures(counts, np.zeros((0, 2)), z, z, z, np.zeros(0, dtype=bool))
    n = counts.astype(float)
    centroid = np.add.reduceat(xy, starts, axis=0) / n[:, None]
    c = xy - np.repeat(centroid, counts, axis=0)  # centred per cluster
    cx, cy = c[:, 0], c[:, 1]
    r2 = cx * cx + cy * cy
    sums = np.add.reduceat(np.column_stack([cx * cx, cx * cy, cy * cy, cx * r2, cy * r2, r2]), starts, axis=0)
    sxx, sxy, syy, sxr, syr, srr = sums.T
    ends = xy[starts + counts - 1] - xy[starts]
    width = np.sqrt((ends * ends).sum(axis=1))
    # Smallest eigenvalue of the 2x2 scatter / n = mean squared distance from the best line.
    half_tr, det = (sxx + syy) / 2.0, sxx * syy - sxy * sxy
    lam_min = np.maximum(half_tr - np.sqrt(np.maximum(half_tr * half_tr - det, 0.0)), 0.0) / n
    with np.errstate(divide="ignore", invalid="ignore"):
        line_ratio = np.where((counts >= 3) & (width > 0), np.sqrt(lam_min) / width, np.nan)
        # Kasa fit x^2+y^2+Dx+Ey+F=0 on centred points: the normal equations
        # decouple into a 2x2 system for (D, E) and F = -mean(r^2).
        dd = -(syy * sxr - sxy * syr) / det
        ee = -(sxx * syr - sxy * sxr) / det
        rad2 = (dd * dd + ee * ee) / 4.0 + srr / n
    fitted = counts >= shape_min_points
    degenerate = ~np.isfinite(rad2) | (np.abs(det) < 1e-18)
    fit_radius = np.where(fitted, np.where(degenerate, np.inf, np.sqrt(np.abs(rad2))), np.nan)
    centre = centroid + np.column_stack([-dd / 2.0, -ee / 2.0])
    farther = np.hypot(centre[:, 0], centre[:, 1]) > np.hypot(centroid[:, 0], centroid[:, 1])
    convex = np.where(fitted & ~degenerate, farther, True)
    return ClusterFeatures(counts, centroid, width, line_ratio, fit_radius, convex)


def features_of(xy: np.ndarray, shape_min_points: int) -> ClusterFeatures:
    """Features of one cluster given as its points (n,2) in scan order (K = 1)."""
    pts = np.asarray(xy, dtype=float).reshape(-1, 2)
    return cluster_features(pts, np.array([0]), np.array([len(pts)]), shape_min_points)


def classify(f: ClusterFeatures, config: TrackerConfig) -> np.ndarray:
    """Class of each cluster, (K,) int: ``REJECT``, ``LEG`` or ``BLOB``."""
    c = config
    ok = (f.count >= c.min_points) & (f.count <= c.max_points)
    ok &= (f.width >= c.leg_min_width) & (f.width <= c.blob_max_width)
    shaped = f.count >= c.shape_min_points
    # nan line_ratio (fewer than 3 points) compares False, i.e. is not "straight".
    ok &= ~(shaped & (f.line_ratio < c.min_curvature_ratio))
    small = f.width <= c.leg_max_width
    arc_ok = f.convex & (f.fit_radius >= c.min_fit_radius) & (f.fit_radius <= c.max_fit_radius)
    ok &= ~(shaped & small & ~arc_ok)  # a single leg must also look like a small convex arc
    return np.where(ok, np.where(small, LEG, BLOB), REJECT)


def object_centres(f: ClusterFeatures, config: TrackerConfig) -> np.ndarray:
    """Centre estimates (K,2) in the scan frame.

    The scanner sees a leg's near arc only, so the centroid lies in front of
    the centre: push it back along the viewing ray by ``leg_center_offset``.
    """
    dist = np.hypot(f.centroid[:, 0], f.centroid[:, 1])
    scale = 1.0 + config.leg_center_offset / np.maximum(dist, 1e-9)
    return f.centroid * scale[:, None]
