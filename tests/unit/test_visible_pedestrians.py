"""Which true pedestrians a scan sees: the ``visible-tracks`` control of the evaluator's tracker path."""
from __future__ import annotations

import numpy as np
import pytest

from services.evaluator.perception import visible_pedestrians

pytestmark = pytest.mark.unit
BEAMS = 360
INC = 2 * np.pi / BEAMS


def _scan_of_circles(centres: np.ndarray, radius: float, range_max: float = 12.0) -> np.ndarray:
    """Ranges of beams from the origin (heading 0) to the nearest circle, inf where none is hit."""
    ranges = np.full(BEAMS, np.inf)
    for k in range(BEAMS):
        d = np.array([np.cos(k * INC), np.sin(k * INC)])
        for c in centres:
            t = c @ d
            miss = c @ c - t * t
            if t > 0 and miss <= radius ** 2:
                r = t - np.sqrt(radius ** 2 - miss)
                ranges[k] = min(ranges[k], r) if r < range_max else ranges[k]
    return ranges


def test_a_pedestrian_behind_another_is_hidden_and_one_beside_is_seen() -> None:
    peds = np.array([[1.0, 0.0], [3.0, 0.0], [0.0, 2.0]])  # the second stands right behind the first
    scan = _scan_of_circles(peds, 0.3)
    seen = visible_pedestrians(scan, 0.0, INC, 12.0, np.zeros(2), 0.0, peds, 0.3)
    assert seen.tolist() == [True, False, True]


def test_beyond_range_nobody_is_seen_and_more_beams_can_be_asked_for() -> None:
    peds = np.array([[1.0, 0.0], [8.0, 0.0]])
    scan = _scan_of_circles(peds, 0.3, range_max=5.0)
    assert visible_pedestrians(scan, 0.0, INC, 5.0, np.zeros(2), 0.0, peds, 0.3).tolist() == [True, False]
    # at 1 m a 0.3 m body spans ~34 beams; asking for more than that hides it
    assert not visible_pedestrians(scan, 0.0, INC, 5.0, np.zeros(2), 0.0, peds, 0.3, min_beams=60).any()
