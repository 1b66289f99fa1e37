"""Scan -> points -> jump-distance clusters, on hand-built range arrays."""
from __future__ import annotations

import math

import numpy as np
import pytest

from splc_domain.tracking import scan_to_points, segment

from .scans import ANGLE_INC, ANGLE_MIN, N_BEAMS, RANGE_MAX, RANGE_MIN

pytestmark = pytest.mark.unit


def clusters_of(ranges: np.ndarray, jump: float = 0.13, gap: int = 2) -> list[list[int]]:
    """Clusters as lists of beam indices."""
    pts = scan_to_points(ranges, ANGLE_MIN, ANGLE_INC, RANGE_MIN, RANGE_MAX)
    return [pts.beams[idx].tolist() for idx in segment(pts, jump, gap)]


def empty() -> np.ndarray:
    return np.full(N_BEAMS, np.inf)


def test_points_use_the_laserscan_angles_and_drop_invalid_readings() -> None:
    r = empty()
    r[180] = 2.0  # straight ahead
    r[270] = 1.0  # left
    r[10] = 0.1  # below range_min
    r[20] = 20.0  # beyond range_max
    r[30] = np.nan
    pts = scan_to_points(r, ANGLE_MIN, ANGLE_INC, RANGE_MIN, RANGE_MAX)
    assert pts.beams.tolist() == [180, 270]
    np.testing.assert_allclose(pts.xy, [[2.0, 0.0], [0.0, 1.0]], atol=1e-12)
    assert pts.full_circle


def test_jump_threshold_splits_between_surfaces_and_not_within_one() -> None:
    r = empty()
    r[100:104] = 2.0  # one surface: neighbours 2 * sin(0.5 deg) * 2 = 0.035 m apart
    r[104:108] = 2.2  # 0.2 m behind: a jump larger than the threshold
    assert clusters_of(r, jump=0.13) == [[100, 101, 102, 103], [104, 105, 106, 107]]
    assert clusters_of(r, jump=0.25) == [list(range(100, 108))]


def test_jump_is_euclidean_so_far_beams_split_even_at_equal_range() -> None:
    r = empty()
    r[50:53] = 10.0  # at 10 m neighbouring beams are 0.175 m apart
    assert clusters_of(r, jump=0.13) == [[50], [51], [52]]
    assert clusters_of(r, jump=0.2) == [[50, 51, 52]]


def test_inf_gaps_longer_than_max_beam_gap_split_a_cluster() -> None:
    r = empty()
    r[[100, 101, 103, 104]] = 1.0  # one dropped beam (102): same object
    r[[110, 114]] = 0.5  # three dropped beams: points 0.035 m apart but split
    assert clusters_of(r, gap=2) == [[100, 101, 103, 104], [110], [114]]
    assert clusters_of(r, gap=0) == [[100, 101], [103, 104], [110], [114]]


def test_a_cluster_across_the_last_and_first_beam_is_joined() -> None:
    r = empty()
    r[[357, 358, 359, 0, 1]] = 1.5  # straight behind, across the seam
    r[180] = 2.0
    got = clusters_of(r)
    assert sorted(map(sorted, got)) == [[0, 1, 357, 358, 359], [180]]
    joined = next(c for c in got if len(c) == 5)
    assert joined == [357, 358, 359, 0, 1]  # scan order kept across the seam


def test_no_join_across_the_seam_on_a_partial_scan() -> None:
    r = empty()[:270]
    r[[0, 1, 268, 269]] = 1.0
    # 270 beams over 270 deg: the first and last beam are not neighbours.
    pts = scan_to_points(r, -0.75 * math.pi, ANGLE_INC, RANGE_MIN, RANGE_MAX)
    assert not pts.full_circle
    assert [pts.beams[i].tolist() for i in segment(pts, 0.13, 2)] == [[0, 1], [268, 269]]


def test_a_closed_ring_is_one_cluster_and_an_empty_scan_none() -> None:
    assert clusters_of(np.full(N_BEAMS, 1.0)) == [list(range(N_BEAMS))]
    assert clusters_of(empty()) == []


def test_invalid_angle_increment_is_rejected() -> None:
    with pytest.raises(ValueError, match="angle_increment"):
        scan_to_points(empty(), ANGLE_MIN, 0.0, RANGE_MIN, RANGE_MAX)
