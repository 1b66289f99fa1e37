"""Simulated LiDAR, static scene and gait model.

Expected ranges are computed here independently of adapters.sim.lidar, one
beam and one circle at a time, with the geometric (projection) form of the
ray-circle intersection rather than the quadratic the module uses.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from adapters.sim.gait import (
    GaitConfig,
    advance_phase,
    leg_circles,
    leg_positions,
    swing_amplitude,
    walking_heading,
)
from adapters.sim.geometry import CircleSpec, PolygonSpec, StaticScene, WallSpec
from adapters.sim.lidar import (
    LidarConfig,
    beam_circle_ranges,
    ray_circle_ranges,
    render_scan,
    render_scans,
    scan_points,
)

pytestmark = pytest.mark.unit

EXACT = LidarConfig(noise_std=0.0)
NO_CIRCLES = (np.zeros((0, 2)), np.zeros(0))
BEAM_AHEAD, BEAM_LEFT, BEAM_BEHIND, BEAM_RIGHT = 180, 270, 0, 90


def expected_scan(cfg: LidarConfig, pose: tuple[float, float, float], centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Closed-form ranges, scalar loops: sensor pose from the mount, then per beam the nearest circle."""
    x, y, th = pose
    mx, my, myaw = cfg.mount
    ox = x + math.cos(th) * mx - math.sin(th) * my
    oy = y + math.sin(th) * mx + math.cos(th) * my
    out = np.full(cfg.num_beams, np.inf)
    for i in range(cfg.num_beams):
        a = th + myaw - math.pi + i * 2.0 * math.pi / cfg.num_beams
        dx, dy = math.cos(a), math.sin(a)
        best = math.inf
        for (cx, cy), r in zip(centres, radii):
            wx, wy = cx - ox, cy - oy
            along = wx * dx + wy * dy  # projection of the centre on the beam
            miss2 = wx * wx + wy * wy - along * along  # squared distance beam line - centre
            if along > 0 and miss2 <= r * r:
                best = min(best, along - math.sqrt(r * r - miss2))
        if cfg.range_min <= best <= cfg.range_max:
            out[i] = best
    return out


def expected_scan_origin(cfg: LidarConfig, pose: tuple[float, float, float]) -> tuple[float, float]:
    x, y, th = pose
    mx, my, _ = cfg.mount
    return x + math.cos(th) * mx - math.sin(th) * my, y + math.sin(th) * mx + math.cos(th) * my


def square_room(half: float = 5.0, thickness: float = 0.1) -> StaticScene:
    c = [(-half, -half), (half, -half), (half, half), (-half, half)]
    return StaticScene([WallSpec(c[i], c[(i + 1) % 4], thickness) for i in range(4)])


# ---------------------------------------------------------------- config / frames


def test_config_matches_laserscan_layout() -> None:
    cfg = LidarConfig()
    angles = cfg.beam_angles()
    assert len(angles) == 360 and cfg.angle_min == -math.pi
    assert cfg.angle_increment == pytest.approx(math.radians(1.0))
    assert angles[-1] == pytest.approx(cfg.angle_max) and cfg.angle_max == pytest.approx(math.pi - math.radians(1))
    assert angles[BEAM_AHEAD] == pytest.approx(0.0, abs=1e-12)
    assert angles[BEAM_LEFT] == pytest.approx(math.pi / 2)
    assert cfg.scan_time == pytest.approx(1 / 5.5)
    for bad in (0.5, 10.5):
        with pytest.raises(ValueError):
            LidarConfig(rate_hz=bad)
    assert LidarConfig(rate_hz=1.0).rate_hz == 1.0 and LidarConfig(rate_hz=10.0).rate_hz == 10.0


@pytest.mark.parametrize(
    ("offset", "beam"), [((3, 0), BEAM_AHEAD), ((0, 3), BEAM_LEFT), ((-3, 0), BEAM_BEHIND), ((0, -3), BEAM_RIGHT)]
)
def test_beam_index_follows_robot_frame(offset: tuple[float, float], beam: int) -> None:
    # Robot at (1, 2) facing +y: robot-frame offsets are rotated by +90 deg into the world.
    th = math.pi / 2
    fx, fy = offset
    centre = np.array([[1 + math.cos(th) * fx - math.sin(th) * fy, 2 + math.sin(th) * fx + math.cos(th) * fy]])
    scan = render_scan(EXACT, (1.0, 2.0, th), centre, np.array([0.3]), None, None)
    assert int(np.argmin(scan)) == beam
    assert scan[beam] == pytest.approx(2.7, abs=1e-6)


def test_mounting_offset_moves_and_turns_the_laser() -> None:
    # Laser 0.5 m ahead of the robot centre, mounted facing backwards.
    cfg = LidarConfig(noise_std=0.0, mount=(0.5, 0.0, math.pi))
    scan = render_scan(cfg, (0.0, 0.0, 0.0), np.array([[3.0, 0.0]]), np.array([0.2]), None, None)
    assert int(np.argmin(scan)) == BEAM_BEHIND
    assert scan[BEAM_BEHIND] == pytest.approx(2.3, abs=1e-6)
    pts = scan_points(cfg, scan)  # in the laser frame: the circle is at -x
    assert pts[np.argmin(np.hypot(*pts.T))] == pytest.approx([-2.3, 0.0], abs=1e-5)


# ---------------------------------------------------------------- circles


@pytest.mark.parametrize("seed", range(8))
def test_random_scenes_match_closed_form(seed: int) -> None:
    rng = np.random.default_rng(seed)
    cfg = LidarConfig(noise_std=0.0, mount=(0.12, -0.05, 0.3))
    pose = (rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-math.pi, math.pi))
    sensor = np.array(expected_scan_origin(cfg, pose))
    centres, radii = [], []
    while len(centres) < 12:
        c, r = sensor + rng.uniform(-6, 6, size=2), rng.uniform(0.05, 0.5)
        if np.hypot(*(c - sensor)) - r > cfg.range_min + 0.01:  # keep the laser outside and out of the blind zone
            centres.append(c)
            radii.append(r)
    centres_a, radii_a = np.array(centres), np.array(radii)
    scan = render_scan(cfg, pose, centres_a, radii_a, None, None)
    expected = expected_scan(cfg, pose, centres_a, radii_a)
    assert scan.dtype == np.float32 and scan.shape == (360,)
    assert np.isinf(expected).any() and np.isfinite(expected).any()  # both hits and misses are checked
    np.testing.assert_allclose(scan, expected, rtol=0, atol=1e-6)
    # The dense reference kernel agrees with the beam-sparse one.
    a = pose[2] + cfg.mount[2] + cfg.beam_angles()
    dense = ray_circle_ranges(sensor, np.stack([np.cos(a), np.sin(a)], 1), centres_a, radii_a)
    np.testing.assert_allclose(beam_circle_ranges(sensor, pose[2] + cfg.mount[2], cfg, centres_a, radii_a), dense, atol=1e-9)


def test_beams_that_miss_are_inf() -> None:
    assert np.isinf(render_scan(EXACT, (0, 0, 0), *NO_CIRCLES, None, None)).all()
    scan = render_scan(EXACT, (0, 0, 0), np.array([[4.0, 0.0]]), np.array([0.1]), None, None)
    assert np.isfinite(scan).sum() == 3 and np.isinf(scan[:170]).all() and np.isinf(scan[190:]).all()


def test_range_limits() -> None:
    r = np.array([0.1])
    ahead = lambda d: render_scan(EXACT, (0, 0, 0), np.array([[d + 0.1, 0.0]]), r, None, None)[BEAM_AHEAD]  # noqa: E731
    assert ahead(11.9) == pytest.approx(11.9, abs=1e-5)
    assert np.isinf(ahead(12.1))  # beyond range_max
    assert ahead(0.2) == pytest.approx(0.2, abs=1e-6)
    assert np.isinf(ahead(0.1))  # below range_min: reported as +inf, not as a short range
    # Laser inside a circle: blinded, every reading is below range_min.
    inside = render_scan(EXACT, (0, 0, 0), np.array([[0.05, 0.0], [3.0, 0.0]]), np.array([0.1, 0.3]), None, None)
    assert np.isinf(inside).all()
    # Static geometry obeys the same limits.
    far_wall = StaticScene([WallSpec((13.0, -1.0), (13.0, 1.0))])
    assert np.isinf(render_scan(EXACT, (0, 0, 0), *NO_CIRCLES, far_wall, None)).all()


# ---------------------------------------------------------------- static scene


def test_wall_at_known_distance_via_pymunk() -> None:
    scene = StaticScene([WallSpec((3.0, -5.0), (3.0, 5.0), thickness=0.1)])
    scan = render_scan(EXACT, (0.0, 0.0, 0.0), *NO_CIRCLES, scene, None)
    assert scan[BEAM_AHEAD] == pytest.approx(2.95, abs=1e-6)
    a = EXACT.beam_angles()
    face = (np.cos(a) > 0) & (np.abs(2.95 * np.tan(a)) < 4.9)  # beams that meet the flat face
    np.testing.assert_allclose(scan[face], 2.95 / np.cos(a[face]), rtol=0, atol=1e-5)
    assert np.isinf(scan[np.cos(a) < 0]).all()
    # Turned to face +y the wall is on the robot's right.
    turned = render_scan(EXACT, (0.0, 0.0, math.pi / 2), *NO_CIRCLES, scene, None)
    assert int(np.argmin(turned)) == BEAM_RIGHT and turned[BEAM_RIGHT] == pytest.approx(2.95, abs=1e-6)


def test_polygon_and_circle_obstacles() -> None:
    scene = StaticScene([PolygonSpec(((4, -1), (5, -1), (5, 1), (4, 1))), CircleSpec((0.0, -3.0), 0.5)])
    scan = render_scan(EXACT, (0.0, 0.0, 0.0), *NO_CIRCLES, scene, None)
    assert scan[BEAM_AHEAD] == pytest.approx(4.0, abs=1e-6)
    assert scan[BEAM_RIGHT] == pytest.approx(2.5, abs=1e-6)


def test_bounding_circle_pruning_loses_no_static_hit() -> None:
    scene = StaticScene([CircleSpec((3.0, 0.5), 0.3), PolygonSpec(((-3, 1), (-2, 1), (-2, 2), (-3, 2))),
                         WallSpec((1.0, -4.0), (-2.0, -3.0), 0.2)])
    pose = (0.2, -0.1, 0.7)
    scan = render_scan(EXACT, pose, *NO_CIRCLES, scene, None)
    a = pose[2] + EXACT.beam_angles()
    d = np.stack([np.cos(a), np.sin(a)], 1)
    brute = scene.cast_rays(np.tile([pose[0], pose[1]], (360, 1)), d, np.full(360, EXACT.range_max))
    np.testing.assert_allclose(scan, brute, rtol=0, atol=1e-6)
    assert 0 < np.isfinite(scan).sum() < 360


def test_moving_circles_and_walls_occlude_each_other() -> None:
    scene = StaticScene([WallSpec((3.0, -5.0), (3.0, 5.0), thickness=0.1)])
    r = np.array([0.06])
    front = render_scan(EXACT, (0, 0, 0), np.array([[1.5, 0.0]]), r, scene, None)
    behind = render_scan(EXACT, (0, 0, 0), np.array([[4.0, 0.0]]), r, scene, None)
    assert front[BEAM_AHEAD] == pytest.approx(1.44, abs=1e-6)
    assert behind[BEAM_AHEAD] == pytest.approx(2.95, abs=1e-6)


def test_empty_scene_never_calls_pymunk(monkeypatch: pytest.MonkeyPatch) -> None:
    empty = StaticScene([])
    assert empty.is_empty and empty.space is None

    def boom(*_: object) -> None:
        raise AssertionError("pymunk ray cast on an empty scene")

    monkeypatch.setattr(StaticScene, "cast_rays", boom)
    c, r = np.array([[2.0, 1.0]]), np.array([0.2])
    np.testing.assert_array_equal(render_scan(EXACT, (0, 0, 0.1), c, r, empty, None),
                                  render_scan(EXACT, (0, 0, 0.1), c, r, None, None))
    assert not empty.touches((0.0, 0.0), 10.0)


def test_disc_contact_with_static_shapes() -> None:
    scene = StaticScene([WallSpec((0.0, 0.0), (4.0, 0.0), thickness=0.1), PolygonSpec(((6, -1), (7, -1), (7, 1), (6, 1))),
                         CircleSpec((10.0, 0.0), 0.5)])
    r = 0.3
    assert scene.touches((2.0, 0.34), r) and not scene.touches((2.0, 0.36), r)  # face at y = 0.05
    assert scene.touches((4.3, 0.0), r) and not scene.touches((4.36, 0.0), r)  # rounded wall end
    assert scene.touches((5.75, 0.0), r) and not scene.touches((5.65, 0.0), r)  # polygon edge at x = 6
    assert scene.touches((10.0, 0.79), r) and not scene.touches((10.0, 0.81), r)  # circle
    assert scene.touches((6.5, 0.0), r)  # fully inside
    many = scene.touches_many(np.array([[2.0, 0.34], [2.0, 0.36], [10.0, 0.0]]), np.array([0.3, 0.3, 0.1]))
    assert many.tolist() == [True, False, True]
    with pytest.raises(ValueError):
        StaticScene([PolygonSpec(((0, 0), (2, 0), (0.5, 0.5), (0, 2)))])  # non-convex


# ---------------------------------------------------------------- legs and noise


def beams_on_leg(distance: float, bearing_deg: float) -> int:
    leg_r = GaitConfig().leg_radius
    b = math.radians(bearing_deg)
    centre = np.array([[distance * math.cos(b), distance * math.sin(b)]])
    return int(np.isfinite(render_scan(EXACT, (0, 0, 0), centre, np.array([leg_r]), None, None)).sum())


def test_leg_beams_at_2m_and_4m() -> None:
    offsets = np.linspace(0.0, 1.0, 21)[:-1]  # leg bearing relative to the beam grid, in beams
    at2 = [beams_on_leg(2.0, 30.0 + o) for o in offsets]
    at4 = [beams_on_leg(4.0, 30.0 + o) for o in offsets]
    print(f"beams per 0.12 m leg: 2 m min/mean/max {min(at2)}/{np.mean(at2):.2f}/{max(at2)}, "
          f"4 m {min(at4)}/{np.mean(at4):.2f}/{max(at4)}")
    assert min(at2) >= 3
    assert 1 <= min(at4) and max(at4) <= 2  # below the 3-point cluster minimum of leg_tracker
    # Mean over bearings = subtended angle / increment (2 asin(r/D) / 1 deg).
    assert np.mean(at2) == pytest.approx(math.degrees(2 * math.asin(0.06 / 2.0)), abs=0.1)


def test_noise_has_configured_std() -> None:
    scene = square_room()
    pose = (0.3, -0.7, 0.2)
    clean = render_scan(EXACT, pose, *NO_CIRCLES, scene, None).astype(float)
    rng = np.random.default_rng(7)
    noisy = render_scans(LidarConfig(noise_std=0.01), np.tile(pose, (30, 1)), *NO_CIRCLES, scene, rng).astype(float)
    residual = (noisy - clean).ravel()
    assert np.isfinite(residual).all()
    assert residual.std() == pytest.approx(0.01, rel=0.05)
    assert abs(residual.mean()) < 5e-4
    again = render_scans(LidarConfig(noise_std=0.01), np.tile(pose, (30, 1)), *NO_CIRCLES, scene, np.random.default_rng(7))
    np.testing.assert_array_equal(again, noisy.astype(np.float32))
    with pytest.raises(ValueError):
        render_scan(LidarConfig(), pose, *NO_CIRCLES, scene, None)


def test_batched_robots_see_each_other_not_themselves() -> None:
    poses = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, math.pi]])
    scans = render_scans(EXACT, poses, *NO_CIRCLES, None, None, robot_radius=0.2)
    assert scans.shape == (2, 360)
    assert scans[0, BEAM_AHEAD] == pytest.approx(2.8, abs=1e-6) and scans[1, BEAM_AHEAD] == pytest.approx(2.8, abs=1e-6)
    assert np.isfinite(scans).sum() == 2 * np.isfinite(scans[0]).sum()
    c, r = np.array([[1.0, 2.0], [-2.0, 0.5]]), np.array([0.3, 0.06])
    batched = render_scans(EXACT, poses, c, r, None, None)
    for b in range(2):
        np.testing.assert_array_equal(batched[b], render_scan(EXACT, poses[b], c, r, None, None))


# ---------------------------------------------------------------- gait


def test_legs_stay_within_hip_width_plus_amplitude() -> None:
    cfg = GaitConfig()
    rng = np.random.default_rng(3)
    pos = rng.uniform(-5, 5, size=(200, 2))
    vel = rng.normal(0, 1.2, size=(200, 2))
    legs = leg_positions(pos, vel, rng.uniform(0, 2 * math.pi, 200), config=cfg)
    assert legs.shape == (200, 2, 2)
    dist = np.linalg.norm(legs - pos[:, None, :], axis=2)
    assert (dist <= cfg.hip_half_width + cfg.max_amplitude + 1e-12).all()
    assert (dist >= cfg.hip_half_width - 1e-12).all()


def test_legs_swing_in_anti_phase_across_the_heading() -> None:
    cfg = GaitConfig()
    pos = np.array([[1.0, -2.0]])
    heading = 0.9
    vel = 2.0 * np.array([[math.cos(heading), math.sin(heading)]])  # beyond full-amplitude speed
    fwd = np.array([math.cos(heading), math.sin(heading)])
    left = np.array([-fwd[1], fwd[0]])
    for phase in np.linspace(0, 2 * math.pi, 9):
        rel = leg_positions(pos, vel, np.array([phase]), config=cfg)[0] - pos[0]
        along, lateral = rel @ fwd, rel @ left
        assert along[0] == pytest.approx(-along[1], abs=1e-12)
        assert along[0] == pytest.approx(cfg.max_amplitude * math.sin(phase), abs=1e-12)
        assert lateral == pytest.approx([cfg.hip_half_width, -cfg.hip_half_width], abs=1e-12)
    # Amplitude is proportional to speed below the full-amplitude speed.
    half = swing_amplitude(np.array([[0.5 * cfg.full_amplitude_speed, 0.0]]), cfg)
    assert half[0] == pytest.approx(0.5 * cfg.max_amplitude)


def test_standing_pedestrian_has_legs_side_by_side_and_keeps_heading() -> None:
    cfg = GaitConfig(hip_half_width=0.12)
    pos, still = np.array([[2.0, 3.0], [0.0, 0.0]]), np.zeros((2, 2))
    prev = np.array([math.pi / 2, 0.4])
    legs = leg_positions(pos, still, np.array([1.3, 4.0]), prev_heading=prev, config=cfg)
    for n in range(2):
        expected_left = pos[n] + 0.12 * np.array([-math.sin(prev[n]), math.cos(prev[n])])
        assert legs[n, 0] == pytest.approx(expected_left, abs=1e-12)
        assert legs[n, 1] == pytest.approx(2 * pos[n] - expected_left, abs=1e-12)
    # No previous heading: face +x, legs along y.
    np.testing.assert_allclose(leg_positions(pos[:1], still[:1], np.array([2.0]), config=cfg)[0],
                               [[2.0, 3.12], [2.0, 2.88]], atol=1e-12)
    assert walking_heading(np.array([[0.01, 0.0], [0.0, 1.0]]), np.array([1.0, 1.0]), cfg) == pytest.approx(
        [1.0, math.pi / 2])


def test_phase_advances_with_distance_walked() -> None:
    cfg = GaitConfig(stride_length=0.7)
    phase = advance_phase(np.array([0.0, 1.0, 6.0]), np.array([[0.35, 0.0], [0.0, 0.0], [0.0, 0.7]]), 1.0, cfg)
    assert phase[0] == pytest.approx(math.pi)  # half a stride walked
    assert phase[1] == pytest.approx(1.0)  # standing: no swing
    assert phase[2] == pytest.approx(6.0)  # a full stride: back where it was, wrapped to [0, 2 pi)
    assert ((phase >= 0) & (phase < 2 * math.pi)).all()


def test_walking_pedestrian_legs_render_as_two_returns() -> None:
    cfg = GaitConfig(leg_diameter=0.14)
    # Walking towards the robot: the legs are side by side across the line of sight.
    legs = leg_positions(np.array([[2.0, 0.0]]), np.array([[-1.3, 0.0]]), np.array([0.0]), config=cfg)
    xy, r = leg_circles(legs, cfg)
    assert xy.shape == (2, 2) and r == pytest.approx([0.07, 0.07])
    scan = render_scan(EXACT, (0, 0, 0), xy, r, None, None)
    hits = np.flatnonzero(np.isfinite(scan))
    assert len(hits) >= 6 and (np.diff(hits) > 1).any()  # two separate clusters, one per leg
