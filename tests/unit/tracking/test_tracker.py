"""LegTracker on hand-built scans: odom frame, association, track management, config."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from splc_domain.tracking import LegTracker, Track, TrackerConfig

from .scans import ANGLE_INC, ANGLE_MIN, RANGE_MAX, RANGE_MIN, person_circles, scan, to_robot

pytestmark = pytest.mark.unit
DT = 0.25


def view(people_odom: list[tuple[float, float]], pose: tuple[float, float, float], rng: np.random.Generator,
         heading: float = 0.0) -> np.ndarray:
    """Scan of people standing at odom positions, from a robot at ``pose``."""
    circles = []
    for p in to_robot(np.array(people_odom).reshape(-1, 2), pose):
        circles += person_circles((float(p[0]), float(p[1])), heading - pose[2])
    return scan(circles, noise=0.01, rng=rng)


def step(tracker: LegTracker, ranges: np.ndarray, pose: tuple[float, float, float], t: float) -> list[Track]:
    return tracker.update(ranges, ANGLE_MIN, ANGLE_INC, RANGE_MIN, RANGE_MAX, pose, t)


def test_a_static_person_seen_from_a_moving_turning_robot_has_no_velocity() -> None:
    rng = np.random.default_rng(4)
    tracker = LegTracker()
    person = (2.0, 1.0)
    tracks: list[Track] = []
    for k in range(16):
        # The robot drives at 0.4 m/s and turns at 0.5 rad/s: in its own frame the
        # person sweeps past at ~1 m/s, in odom the person stays put.
        pose = (0.1 * k, -0.05 * k, 0.125 * k)
        tracks = step(tracker, view([person], pose, rng), pose, k * DT)
    assert len(tracks) == 1
    np.testing.assert_allclose(tracks[0].position, person, atol=0.05)
    assert np.hypot(*tracks[0].velocity) < 0.1
    assert tracks[0].covariance.shape == (4, 4)


def test_a_walking_person_gets_its_velocity_in_odom() -> None:
    rng = np.random.default_rng(5)
    tracker = LegTracker()
    for k in range(16):
        pose = (0.0, 0.0, 0.1 * k)  # turning on the spot
        person = (1.0 + 0.8 * k * DT, -1.0 + 0.4 * k * DT)
        tracks = step(tracker, view([person], pose, rng, heading=math.atan2(0.4, 0.8)), pose, k * DT)
    assert len(tracks) == 1
    np.testing.assert_allclose(tracks[0].velocity, [0.8, 0.4], atol=0.15)
    np.testing.assert_allclose(tracks[0].position, person, atol=0.08)


def test_confirmation_after_m_hits_and_deletion_after_the_coasting_time() -> None:
    rng = np.random.default_rng(6)
    cfg = TrackerConfig(confirm_hits=2, confirm_window=3, max_coast_s=1.0, max_position_std=10.0)
    tracker = LegTracker(cfg)
    pose = (0.0, 0.0, 0.0)
    person, nobody = view([(1.5, 0.0)], pose, rng), np.full(360, np.inf)
    assert step(tracker, person, pose, 0.0) == []  # tentative after one hit
    first = step(tracker, person, pose, 0.25)
    assert [t.id for t in first] == [1]  # confirmed at the second hit
    alive = [len(step(tracker, nobody, pose, 0.25 + DT * k)) for k in range(1, 7)]
    # Coasting 0.25 .. 1.0 s is kept, 1.25 s is over max_coast_s.
    assert alive == [1, 1, 1, 1, 0, 0]


def test_a_tentative_track_without_enough_hits_never_confirms() -> None:
    rng = np.random.default_rng(7)
    tracker = LegTracker(TrackerConfig(confirm_hits=3, confirm_window=4))
    pose = (0.0, 0.0, 0.0)
    person, nobody = view([(1.5, 0.0)], pose, rng), np.full(360, np.inf)
    pattern = [person, nobody, nobody, person, person, person]  # 1 hit in the first window
    got = [step(tracker, r, pose, DT * k) for k, r in enumerate(pattern)]
    assert got[:5] == [[], [], [], [], []]
    assert [t.id for t in got[5]] == [2]  # a fresh track (id 2) born at scan 3, confirmed at its third hit
    assert tracker.all_tracks == [(2, True)]


def test_deletion_when_the_position_std_grows_too_large() -> None:
    rng = np.random.default_rng(8)
    cfg = TrackerConfig(max_coast_s=100.0, max_position_std=0.3)
    tracker = LegTracker(cfg)
    pose = (0.0, 0.0, 0.0)
    person, nobody = view([(1.5, 0.0)], pose, rng), np.full(360, np.inf)
    for k in range(4):
        step(tracker, person, pose, DT * k)
    alive = [len(step(tracker, nobody, pose, DT * (4 + k))) for k in range(20)]
    assert alive[0] == 1 and alive[-1] == 0
    assert 1 < alive.index(0) < 20


def test_a_far_detection_starts_a_new_track_instead_of_dragging_the_old_one() -> None:
    rng = np.random.default_rng(9)
    tracker = LegTracker()
    pose = (0.0, 0.0, 0.0)
    for k in range(8):
        tracks = step(tracker, view([(1.5, 0.0)], pose, rng), pose, DT * k)
    old = tracks[0]
    # The first person vanishes and someone appears 1.5 m away in the next scan.
    for k in range(8, 10):
        tracks = step(tracker, view([(1.5, 1.5)], pose, rng), pose, DT * k)
    by_id = {t.id: t for t in tracks}
    assert old.id in by_id and len(by_id) == 2
    np.testing.assert_allclose(by_id[old.id].position, old.position, atol=0.1)  # coasting, not pulled away
    new = next(t for t in tracks if t.id != old.id)
    np.testing.assert_allclose(new.position, (1.5, 1.5), atol=0.05)


def test_two_people_keep_their_ids_while_passing() -> None:
    rng = np.random.default_rng(10)
    tracker = LegTracker()
    pose = (0.0, 0.0, 0.0)
    ids: list[dict[int, int]] = []
    for k in range(20):
        a = (1.0 + 0.1 * k, 0.6)  # walking +x at 0.4 m/s
        b = (3.0 - 0.1 * k, -0.6)  # walking -x, 1.2 m beside it
        tracks = step(tracker, view([a, b], pose, rng), pose, DT * k)
        if len(tracks) == 2:
            # Which track is on the +y side tells who is who.
            ids.append({int(t.position[1] > 0): t.id for t in tracks})
    assert len(ids) >= 15 and all(m == ids[0] for m in ids)


def test_a_stamp_going_back_resets_the_tracker_and_ids_stay_unique() -> None:
    rng = np.random.default_rng(11)
    tracker = LegTracker()
    pose = (0.0, 0.0, 0.0)
    person = view([(1.5, 0.0)], pose, rng)
    for k in range(3):
        before = step(tracker, person, pose, 10.0 + DT * k)
    assert [t.id for t in before] == [1]
    assert step(tracker, person, pose, 5.0) == []  # replayed from an earlier time: start over
    assert [t.id for t in step(tracker, person, pose, 5.25)] == [2]
    with pytest.raises(ValueError, match="stamp_s"):
        step(tracker, person, pose, float("nan"))


def test_config_defaults_are_valid_and_bad_values_name_their_field() -> None:
    cfg = TrackerConfig()
    assert cfg.gate_chi2 > 0 and cfg.confirm_window >= cfg.confirm_hits
    bad = {
        "jump_distance": -0.1,
        "measurement_std": 0.0,
        "accel_std": float("nan"),
        "min_points": 2.5,
        "single_leg_starts_track": 1,
        "confirm_window": 1,  # < confirm_hits
        "blob_max_width": 0.1,  # < leg_max_width
        "shape_min_points": 2,
        "max_points": 1,
    }
    for name, value in bad.items():
        with pytest.raises(ValueError, match=name):
            replace(cfg, **{name: value})
    with pytest.raises(AttributeError):
        cfg.jump_distance = 0.2  # type: ignore[misc]
