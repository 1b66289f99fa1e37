"""Leg-candidate features: a 0.12 m leg passes at 1-3 m, walls and big blobs do not."""
from __future__ import annotations

import math

import numpy as np
import pytest

from splc_domain.tracking import BLOB, LEG, REJECT, TrackerConfig, classify, detect_legs, features_of, scan_to_points, segment

from .scans import ANGLE_INC, ANGLE_MIN, LEG_R, RANGE_MAX, RANGE_MIN, scan

pytestmark = pytest.mark.unit
CFG = TrackerConfig()


def classes(ranges: np.ndarray, cfg: TrackerConfig = CFG) -> list[int]:
    pts = scan_to_points(ranges, ANGLE_MIN, ANGLE_INC, RANGE_MIN, RANGE_MAX)
    return [int(classify(features_of(pts.xy[i], cfg.shape_min_points), cfg)[0])
            for i in segment(pts, cfg.jump_distance, cfg.max_beam_gap)]


@pytest.mark.parametrize("distance", [1.0, 1.5, 2.0, 2.5, 3.0])
def test_a_leg_is_a_leg_candidate_at_1_to_3_m(distance: float) -> None:
    rng = np.random.default_rng(7)
    accepted = 0
    for bearing in np.linspace(-3.0, 3.0, 25):  # every sub-beam offset of the leg
        cx, cy = distance * math.cos(bearing), distance * math.sin(bearing)
        got = classes(scan([(cx, cy, LEG_R)], noise=0.01, rng=rng))
        accepted += got == [LEG]
    assert accepted >= 24  # at 3 m a leg has only ~2.3 beams: allow one unlucky draw


def test_the_leg_centre_is_corrected_for_the_visible_arc() -> None:
    found = detect_legs(CFG, scan([(2.0, 0.5, LEG_R)]), ANGLE_MIN, ANGLE_INC, RANGE_MIN, RANGE_MAX)
    assert len(found.legs) == 1
    # The raw centroid lies ~0.05 m in front of the centre; the corrected one within 0.02 m.
    assert np.hypot(*(found.legs[0] - [2.0, 0.5])) < 0.02


@pytest.mark.parametrize("distance", [1.0, 2.0, 3.0])
def test_a_wall_segment_is_rejected(distance: float) -> None:
    # A 1.5 m wall across the view, and one seen obliquely.
    across = (distance, -0.75, distance, 0.75)
    oblique = (distance, -0.5, distance + 1.0, 1.0)
    for wall in (across, oblique):
        got = classes(scan(segments=[wall], noise=0.01, rng=np.random.default_rng(1)))
        assert got and set(got) == {REJECT}


def test_a_flat_piece_as_wide_as_two_legs_is_rejected_by_its_straightness() -> None:
    # 0.3 m of wall at 1 m: the width of a two-leg blob, but a straight line.
    ranges = scan(segments=[(1.0, -0.15, 1.0, 0.15)], noise=0.002, rng=np.random.default_rng(2))
    pts = scan_to_points(ranges, ANGLE_MIN, ANGLE_INC, RANGE_MIN, RANGE_MAX)
    f = features_of(pts.xy, CFG.shape_min_points)
    assert CFG.leg_max_width < f.width[0] < CFG.blob_max_width
    assert f.line_ratio[0] < CFG.min_curvature_ratio
    assert classes(ranges) == [REJECT]


@pytest.mark.parametrize("distance", [1.0, 2.0, 3.0])
def test_a_half_metre_blob_is_rejected(distance: float) -> None:
    for seed in range(10):  # noise sometimes splits an edge point off: that must not help it through
        got = classes(scan([(distance, 0.3, 0.25)], noise=0.01, rng=np.random.default_rng(seed)))
        assert got and set(got) == {REJECT}


def test_two_legs_merged_into_one_cluster_are_a_blob() -> None:
    # Thresholds that bridge the 0.08 m (3-beam) gap between the legs at 1.5 m.
    cfg = TrackerConfig(jump_distance=0.2, max_beam_gap=5)
    legs = [(1.5, 0.1, LEG_R), (1.5, -0.1, LEG_R)]
    assert classes(scan(legs), cfg) == [BLOB]
    assert classes(scan(legs), CFG) == [LEG, LEG]


def test_too_few_and_too_many_points_are_rejected() -> None:
    cfg = TrackerConfig(min_points=3, max_points=10)
    one = np.full(360, np.inf)
    one[100:102] = 2.0  # two points
    assert classes(one, cfg) == [REJECT]
    assert classes(scan([(0.4, 0.0, LEG_R)]), cfg) == [REJECT]  # ~17 points at 0.4 m


def test_shape_features_of_a_close_leg() -> None:
    ranges = scan([(0.8, 0.0, LEG_R)], noise=0.0)
    pts = scan_to_points(ranges, ANGLE_MIN, ANGLE_INC, RANGE_MIN, RANGE_MAX)
    f = features_of(pts.xy, CFG.shape_min_points)
    assert f.count[0] >= CFG.shape_min_points
    assert f.fit_radius[0] == pytest.approx(LEG_R, abs=0.005)  # noise-free arc: exact circle
    assert bool(f.convex[0])
    assert 0.08 < f.width[0] < 0.125
