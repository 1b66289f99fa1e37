"""One scan -> leg, two-leg-blob and fragment centres -> person observations.

The steps of :mod:`.segmentation` and :mod:`.features` for a whole scan, in
the scan (robot) frame; :func:`detect` also pairs the legs into people
(:mod:`.pairing`), optionally guided by the tracks' predicted positions.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import TrackerConfig
from .features import BLOB, LEG, classify, cluster_features, object_centres
from .pairing import PersonObservation, claim_legs, people_from_legs, to_odom
from .segmentation import cluster_runs, scan_to_points


@dataclass(frozen=True, slots=True)
class LegDetections:
    """Centres (k,2) of the leg candidates, two-leg blobs and one-point fragments of one scan."""

    legs: np.ndarray
    blobs: np.ndarray
    fragments: np.ndarray

    def to_odom(self, pose: tuple[float, float, float] | np.ndarray) -> LegDetections:
        """The same detections in odom, for a scan taken at robot ``pose`` (x, y, yaw)."""
        n, m = len(self.legs), len(self.blobs)
        moved = to_odom(np.concatenate([self.legs, self.blobs, self.fragments]), pose)  # one transform
        return LegDetections(moved[:n], moved[n : n + m], moved[n + m :])


def detect_legs(
    config: TrackerConfig,
    scan_ranges: np.ndarray,
    angle_min: float,
    angle_increment: float,
    range_min: float,
    range_max: float,
) -> LegDetections:
    """Leg candidates of one scan, in the scan frame."""
    c = config
    points = scan_to_points(scan_ranges, angle_min, angle_increment, range_min, range_max)
    runs = cluster_runs(points, c.jump_distance, c.max_beam_gap)
    # Cheap count filter first: most clusters of a cluttered scan fail it.
    keep = (runs.counts >= c.min_points) & (runs.counts <= c.max_points)
    starts, counts = runs.starts[keep], runs.counts[keep]
    packed = np.cumsum(counts) - counts  # starts within the packed point array
    idx = runs.order[np.repeat(starts - packed, counts) + np.arange(counts.sum())]
    f = cluster_features(points.xy[idx], packed, counts, c.shape_min_points)
    kind = classify(f, c)
    centres = object_centres(f, c)
    frag = np.zeros((0, 2))
    if c.fragment_pair_distance > 0:
        frag = points.xy[runs.order[runs.starts[runs.counts < c.min_points]]]
        # A fragment is the nearest visible sliver of a leg: push it back
        # along the ray like a full leg's centroid.
        frag = frag * (1.0 + c.leg_center_offset / np.maximum(np.hypot(*frag.T), 1e-9))[:, None]
    return LegDetections(centres[kind == LEG], centres[kind == BLOB], frag)


def observations(
    config: TrackerConfig, found: LegDetections, track_xy: np.ndarray | None = None
) -> list[PersonObservation]:
    """People from ``found``; ``track_xy`` (T,2), in the same frame, guides the pairing."""
    owners = frag_owners = None
    if track_xy is not None and len(track_xy) and config.leg_claim_radius > 0:
        owners = claim_legs(found.legs, track_xy, config.leg_claim_radius)
        frag_owners = claim_legs(found.fragments, track_xy, config.leg_claim_radius)
    return people_from_legs(found.legs, found.blobs, config.pair_max_distance,
                            found.fragments, config.fragment_pair_distance, owners, frag_owners)


def detect(
    config: TrackerConfig,
    scan_ranges: np.ndarray,
    angle_min: float,
    angle_increment: float,
    range_min: float,
    range_max: float,
) -> list[PersonObservation]:
    """Person observations of one scan in the scan frame, without track guidance."""
    return observations(config, detect_legs(config, scan_ranges, angle_min, angle_increment, range_min, range_max))
