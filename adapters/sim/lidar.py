"""Simulated 2-D LiDAR (RPLIDAR A1-like) for the simulator adapter.

Frames and conventions (those of ``sensor_msgs/LaserScan`` and REP 103):

* World frame: x/y in metres, yaw counter-clockwise from +x.
* Robot pose ``(x, y, theta)``: the robot frame's origin in the world and its
  yaw; robot frame x points forward, y to the left.
* The sensor (laser) frame is the robot frame moved by the mounting offset
  ``LidarConfig.mount = (mx, my, myaw)``, given in the robot frame. Its world
  pose is ``(x + cos(theta)*mx - sin(theta)*my, y + sin(theta)*mx + cos(theta)*my,
  theta + myaw)`` (:func:`sensor_pose`). With the default offset 0 the laser
  frame *is* the robot frame.
* Beam ``i`` (0 <= i < num_beams) points at ``angle_min + i * angle_increment``
  in the laser frame, with ``angle_min = -pi`` and ``angle_increment =
  2*pi/num_beams``: 0 is straight ahead (+x), +pi/2 is to the left (+y),
  counter-clockwise positive. With 360 beams, index 0 looks backwards (-pi),
  index 90 to the right, 180 forwards and 270 to the left. ``angle_max`` is the
  angle of the last beam, ``pi - angle_increment``, as LaserScan defines it.
* A range is the distance from the laser origin to the first surface along the
  beam (metres, float32).

Invalid readings are ``+inf``: a beam with no surface within ``range_max``, and
also any reading below ``range_min`` (a surface closer than the sensor can
measure, or the laser origin inside an object). REP 117 would use ``-inf`` for
"too close"; we use ``+inf`` for both so that consumers need one test,
``np.isfinite``, and ``min(scan)`` stays a meaningful obstacle distance. Every
finite reading therefore lies in ``[range_min, range_max]``.

Noise: Gaussian, ``noise_std`` metres, added to the true range before the
range limits are applied (so a noisy reading that leaves the valid interval is
dropped, as on the real sensor). One normal draw per beam is taken whether or
not the beam hits, so the generator's stream does not depend on the scene.
Dropout: with ``dropout`` > 0 each beam independently returns no reading
(``inf``) with that probability, one uniform draw per beam after the noise
(none at 0, so the default sensor's stream is unchanged): a harsher sensor,
dark or shiny surfaces that return nothing.

Geometry: moving circles (pedestrian legs, other robots) are intersected with
the beams in closed form in numpy; static walls and obstacles are ray cast
with pymunk's ``segment_query_first`` (:class:`~adapters.sim.geometry.StaticScene`),
only for beams that can reach a static shape before the nearest circle hit.
The robot's own body is never in the circle list (or is excluded by
:func:`render_scans`), so the robot does not see itself.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from splc_domain import turtlebot4 as tb4

if TYPE_CHECKING:  # pymunk only where a scene is cast against: a config (a service's defaults) stays light to import
    from adapters.sim.geometry import StaticScene


@dataclass(frozen=True)
class LidarConfig:
    """An RPLIDAR A1M8-like scanner: 360 beams at ~1 deg, 0.15-12 m, 5.5 Hz."""

    num_beams: int = tb4.LIDAR_BEAMS
    range_min: float = 0.15
    range_max: float = 12.0
    rate_hz: float = tb4.LIDAR_HZ
    noise_std: float = 0.01
    #: Probability that a beam returns nothing (see the module docstring).
    dropout: float = 0.0
    #: Laser frame in the robot frame: (x forward m, y left m, yaw rad).
    mount: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if self.num_beams < 1:
            raise ValueError("num_beams must be >= 1")
        if not 0.0 <= self.range_min < self.range_max:
            raise ValueError("need 0 <= range_min < range_max")
        if not 1.0 <= self.rate_hz <= 10.0:
            raise ValueError(f"rate_hz must be within the A1's 1-10 Hz, got {self.rate_hz}")
        if self.noise_std < 0:
            raise ValueError("noise_std must be >= 0")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout}")

    @property
    def angle_min(self) -> float:
        return -math.pi

    @property
    def angle_increment(self) -> float:
        return 2.0 * math.pi / self.num_beams

    @property
    def angle_max(self) -> float:
        """Angle of the last beam (LaserScan convention), pi - angle_increment."""
        return self.angle_min + (self.num_beams - 1) * self.angle_increment

    @property
    def scan_time(self) -> float:
        """Seconds between scans (LaserScan ``scan_time``)."""
        return 1.0 / self.rate_hz

    @property
    def time_increment(self) -> float:
        """Seconds between beams (LaserScan ``time_increment``); scans here are
        rendered at one instant, this is only for the message header."""
        return self.scan_time / self.num_beams

    def beam_angles(self) -> np.ndarray:
        """Beam angles in the laser frame, (num_beams,) float64."""
        return self.angle_min + np.arange(self.num_beams) * self.angle_increment


def sensor_pose(config: LidarConfig, robot_pose: np.ndarray | tuple[float, float, float]) -> np.ndarray:
    """World pose (x, y, yaw) of the laser frame for robot pose(s) (..., 3)."""
    pose = np.asarray(robot_pose, dtype=float)
    x, y, th = pose[..., 0], pose[..., 1], pose[..., 2]
    mx, my, myaw = config.mount
    c, s = np.cos(th), np.sin(th)
    return np.stack([x + c * mx - s * my, y + s * mx + c * my, th + myaw], axis=-1)


def ray_circle_ranges(
    origin: np.ndarray, directions: np.ndarray, centres: np.ndarray, radii: np.ndarray
) -> np.ndarray:
    """Distance from ``origin`` (2,) along unit ``directions`` (K,2) to the nearest circle, (K,).

    Dense reference form, any ray directions: every ray against every circle.
    ``inf`` where a ray meets no circle ahead; 0 for every ray when the origin
    lies inside (or on) a circle. Tangent rays count as hits. The scanner uses
    :func:`beam_circle_ranges`, which gives the same numbers faster.
    """
    if len(centres) == 0:
        return np.full(len(directions), np.inf)
    f = origin[None, :] - centres  # (M,2) circle centre -> origin
    b = directions @ f.T  # (K,M): d.f, negative when the circle is ahead
    cc = np.einsum("ij,ij->i", f, f) - radii * radii  # (M,): > 0 outside the circle
    disc = b * b - cc[None, :]
    hit = (disc >= 0.0) & (b < 0.0)
    root = np.sqrt(np.where(hit, disc, 0.0))
    # Near root t = -b - sqrt(disc), written as cc / (-b + sqrt(disc)) so it
    # stays accurate when the origin is close to the circle (cc -> 0).
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(hit, cc[None, :] / (root - b), np.inf)
    t = np.where(cc[None, :] <= 0.0, 0.0, t)
    return t.min(axis=1)


def beam_circle_ranges(
    origin: np.ndarray, yaw: float, config: LidarConfig, centres: np.ndarray, radii: np.ndarray
) -> np.ndarray:
    """Like :func:`ray_circle_ranges` for the scanner's evenly spaced beams, (num_beams,).

    A circle at distance ``D`` subtends only ``+-asin(r/D)`` around its bearing,
    so at 1 deg a leg meets 1-4 beams, not 360. The beams each circle can hit
    are found from its bearing (plus one beam of margin either side, so rounding
    cannot lose a grazing beam), and the exact closed-form test runs only on
    those (beam, circle) pairs: O(hit pairs) instead of O(beams x circles).
    """
    k = config.num_beams
    ranges = np.full(k, np.inf)
    if len(centres) == 0:
        return ranges
    rel = centres - origin[None, :]  # (M,2) origin -> circle centre
    dist2 = np.einsum("ij,ij->i", rel, rel)
    cc = dist2 - radii * radii  # > 0 outside the circle
    if np.any(cc <= 0.0):
        return np.zeros(k)  # origin inside a circle: it blinds every beam
    dist = np.sqrt(dist2)
    half = np.arcsin(np.minimum(radii / dist, 1.0))
    bearing = np.arctan2(rel[:, 1], rel[:, 0]) - yaw  # in the laser frame
    inc = config.angle_increment
    lo = np.floor((bearing - half - config.angle_min) / inc).astype(np.int64) - 1
    hi = np.ceil((bearing + half - config.angle_min) / inc).astype(np.int64) + 1
    count = np.minimum(hi - lo + 1, k)
    circle = np.repeat(np.arange(len(centres)), count)
    first = np.repeat(np.cumsum(count) - count, count)
    beam = np.mod(np.repeat(lo, count) + (np.arange(len(circle)) - first), k)
    angle = yaw + config.angle_min + beam * inc
    # b = d.(origin - centre) < 0 when the circle is ahead along the beam.
    b = -(np.cos(angle) * rel[circle, 0] + np.sin(angle) * rel[circle, 1])
    disc = b * b - cc[circle]
    hit = (disc >= 0.0) & (b < 0.0)
    b, disc, c = b[hit], disc[hit], cc[circle[hit]]
    # Near root -b - sqrt(disc) in the cancellation-free form (see ray_circle_ranges).
    np.minimum.at(ranges, beam[hit], c / (np.sqrt(disc) - b))
    return ranges


def _render_one(
    config: LidarConfig,
    pose: np.ndarray,
    centres: np.ndarray,
    radii: np.ndarray,
    scene: StaticScene | None,
) -> np.ndarray:
    """Noise-free true ranges (K,) float64 of one laser at world ``pose``; inf = no hit."""
    origin, yaw = pose[:2], float(pose[2])
    # Circles entirely out of range can never be hit: drop them first.
    if len(centres):
        near = np.hypot(*(centres - origin).T) - radii <= config.range_max
        centres, radii = centres[near], radii[near]
    ranges = beam_circle_ranges(origin, yaw, config, centres, radii)
    if scene is not None and not scene.is_empty:
        reach = np.minimum(ranges, config.range_max)
        # Bounding circles in numpy first: pymunk's per-ray Python call is the
        # expensive part (~7 us), so only cast beams that may meet a static
        # shape before the nearest moving circle.
        bound = beam_circle_ranges(origin, yaw, config, scene.bound_xy, scene.bound_r)
        todo = np.flatnonzero(bound < reach)
        if len(todo):
            world = yaw + config.angle_min + todo * config.angle_increment
            directions = np.stack([np.cos(world), np.sin(world)], axis=1)
            static = scene.cast_rays(np.broadcast_to(origin, (len(todo), 2)), directions, reach[todo])
            ranges[todo] = np.minimum(ranges[todo], static)
    return ranges


def render_scans(
    config: LidarConfig,
    robot_poses: np.ndarray,
    circles_xy: np.ndarray,
    circles_r: np.ndarray,
    scene: StaticScene | None,
    rng: np.random.Generator | None,
    *,
    robot_radius: float | None = None,
) -> np.ndarray:
    """Scans of B robots at once, (B, num_beams) float32.

    ``robot_poses`` (B,3) world poses; ``circles_xy`` (M,2), ``circles_r`` (M,)
    world circles every robot sees (legs, furniture on wheels). With
    ``robot_radius`` each robot also sees the other B-1 robots as circles of
    that radius at their pose, but not itself. ``rng`` may be None only when
    ``config.noise_std == 0``; noise draws are (B, num_beams), row b for robot b.
    """
    poses = np.asarray(robot_poses, dtype=float).reshape(-1, 3)
    centres = np.asarray(circles_xy, dtype=float).reshape(-1, 2)
    radii = np.broadcast_to(np.asarray(circles_r, dtype=float), (len(centres),))
    if (config.noise_std > 0 or config.dropout > 0) and rng is None:
        raise ValueError("a noisy LiDAR needs an rng (numpy Generator)")
    lasers = sensor_pose(config, poses)
    out = np.empty((len(poses), config.num_beams))
    for b, laser in enumerate(lasers):
        c, r = centres, radii
        if robot_radius is not None and len(poses) > 1:
            others = np.delete(poses[:, :2], b, axis=0)
            c = np.concatenate([centres, others])
            r = np.concatenate([radii, np.full(len(others), float(robot_radius))])
        out[b] = _render_one(config, laser, c, r, scene)
    out[out > config.range_max] = np.inf
    if config.noise_std > 0:
        assert rng is not None
        out += rng.normal(0.0, config.noise_std, size=out.shape)  # inf + x stays inf
    if config.dropout > 0:
        assert rng is not None
        out[rng.random(out.shape) < config.dropout] = np.inf
    out[(out < config.range_min) | (out > config.range_max)] = np.inf
    return out.astype(np.float32)


def render_scan(
    config: LidarConfig,
    robot_pose: np.ndarray | tuple[float, float, float],
    circles_xy: np.ndarray,
    circles_r: np.ndarray,
    scene: StaticScene | None,
    rng: np.random.Generator | None,
) -> np.ndarray:
    """One scan, (num_beams,) float32, of a robot at world ``robot_pose`` (x, y, theta).

    ``circles_xy`` (M,2) / ``circles_r`` (M,) are world circles (legs from
    :func:`adapters.sim.gait.leg_circles`, other robots); ``scene`` the static
    geometry (None or empty: no pymunk call at all). See the module docstring
    for frames, invalid readings (+inf) and noise.
    """
    return render_scans(config, np.asarray(robot_pose, dtype=float)[None, :], circles_xy, circles_r, scene, rng)[0]


def render_world_scans(
    config: LidarConfig,
    robot_poses: np.ndarray,
    circles_xy: np.ndarray,
    circles_r: np.ndarray,
    rngs: list[np.random.Generator] | None,
) -> np.ndarray:
    """Scans of B robots each in its own world, (B, num_beams) float32, vectorised over worlds.

    Robot ``b`` at world pose ``robot_poses[b]`` sees only its own world's
    circles ``circles_xy[b]`` (M,2) / ``circles_r[b]`` (M,), and no static
    scene (the lockstep crowd worlds have none). The numbers are those of
    :func:`render_scan` called once per robot (same closed form, same beam
    selection, same range limits), and robot ``b``'s noise is drawn from
    ``rngs[b]`` exactly as :func:`render_scan` draws it, so a robot's scan
    does not depend on which other worlds share the batch. ``rngs`` may be
    None only when ``config.noise_std == 0``.
    """
    poses = np.asarray(robot_poses, dtype=float).reshape(-1, 3)
    nb, k = len(poses), config.num_beams
    centres = np.asarray(circles_xy, dtype=float).reshape(nb, -1, 2)
    radii = np.broadcast_to(np.asarray(circles_r, dtype=float), centres.shape[:2])
    if (config.noise_std > 0 or config.dropout > 0) and (rngs is None or len(rngs) != nb):
        raise ValueError("a noisy LiDAR needs one rng (numpy Generator) per robot")
    lasers = sensor_pose(config, poses)
    ranges = np.full((nb, k), np.inf)
    if centres.shape[1]:
        origin, yaw = lasers[:, :2], lasers[:, 2]
        rel = centres - origin[:, None, :]  # (B,M,2) origin -> circle centre
        dist2 = rel[..., 0] * rel[..., 0] + rel[..., 1] * rel[..., 1]
        cc = dist2 - radii * radii  # > 0 outside the circle
        blind = (cc <= 0.0).any(axis=1)  # origin inside a circle: it blinds every beam
        dist = np.sqrt(dist2)
        near = (dist - radii <= config.range_max) & ~blind[:, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            half = np.arcsin(np.minimum(radii / dist, 1.0))
        bearing = np.arctan2(rel[..., 1], rel[..., 0]) - yaw[:, None]  # in the laser frame
        inc = config.angle_increment
        lo = np.floor((bearing - half - config.angle_min) / inc)
        hi = np.ceil((bearing + half - config.angle_min) / inc)
        sel = np.flatnonzero(near)  # (world, circle) pairs, flattened b * M + m
        lo_i = lo.reshape(-1)[sel].astype(np.int64) - 1
        count = np.minimum(hi.reshape(-1)[sel].astype(np.int64) + 1 - lo_i + 1, k)
        pair = np.repeat(sel, count)
        first = np.repeat(np.cumsum(count) - count, count)
        beam = np.mod(np.repeat(lo_i, count) + (np.arange(len(pair)) - first), k)
        world = pair // centres.shape[1]
        angle = yaw[world] + config.angle_min + beam * inc
        rx, ry = rel[..., 0].reshape(-1)[pair], rel[..., 1].reshape(-1)[pair]
        b = -(np.cos(angle) * rx + np.sin(angle) * ry)  # < 0 when the circle is ahead along the beam
        disc = b * b - cc.reshape(-1)[pair]
        hit = (disc >= 0.0) & (b < 0.0)
        # Near root -b - sqrt(disc) in the cancellation-free form (see ray_circle_ranges).
        np.minimum.at(ranges.reshape(-1), world[hit] * k + beam[hit], cc.reshape(-1)[pair[hit]] / (np.sqrt(disc[hit]) - b[hit]))
        ranges[blind] = 0.0
    ranges[ranges > config.range_max] = np.inf
    if config.noise_std > 0:
        assert rngs is not None
        for row, rng in zip(ranges, rngs):
            row += rng.normal(0.0, config.noise_std, size=k)  # inf + x stays inf
    if config.dropout > 0:
        assert rngs is not None
        for row, rng in zip(ranges, rngs):
            row[rng.random(k) < config.dropout] = np.inf
    ranges[(ranges < config.range_min) | (ranges > config.range_max)] = np.inf
    return ranges.astype(np.float32)


def scan_points(config: LidarConfig, scan: np.ndarray) -> np.ndarray:
    """Valid readings as points in the laser frame, (n,2): (r cos a, r sin a)."""
    angles = config.beam_angles()
    ok = np.isfinite(scan)
    r = scan[ok].astype(float)
    return np.stack([r * np.cos(angles[ok]), r * np.sin(angles[ok])], axis=1)


def _benchmark() -> None:
    """Per-scan wall time on this machine for a few typical scenes."""
    import time

    from adapters.sim.gait import initial_phase, leg_circles, leg_positions
    from adapters.sim.geometry import CircleSpec, PolygonSpec, StaticScene, WallSpec

    rng = np.random.default_rng(0)
    cfg = LidarConfig()
    n_ped = 20
    ped = rng.uniform(-4.0, 4.0, size=(n_ped, 2))
    vel = rng.normal(0.0, 1.0, size=(n_ped, 2))
    xy, r = leg_circles(leg_positions(ped, vel, initial_phase(n_ped, rng)))
    room = StaticScene(
        [WallSpec((-6, -6), (6, -6)), WallSpec((6, -6), (6, 6)), WallSpec((6, 6), (-6, 6)), WallSpec((-6, 6), (-6, -6))]
        + [CircleSpec((2.0, 2.0), 0.3), PolygonSpec(((-3, 1), (-2, 1), (-2, 2), (-3, 2)))]
    )
    pillars = StaticScene([CircleSpec((3.0, 0.0), 0.3), PolygonSpec(((-3, 1), (-2, 1), (-2, 2), (-3, 2)))])
    poses = np.array([[0.5, -0.5, 0.3]])
    cases = [
        ("40 legs, no scene", None, 1),
        ("40 legs, 2 obstacles (no walls)", pillars, 1),
        ("40 legs, closed room + 2 obstacles", room, 1),
        ("0 legs, closed room + 2 obstacles", room, 1),
        ("8 robots batched, 40 legs + robots, no scene", None, 8),
        ("8 robots batched, 40 legs + robots, room", room, 8),
    ]
    for name, scene, n_rob in cases:
        c_xy, c_r = (xy, r) if not name.startswith("0 legs") else (np.zeros((0, 2)), np.zeros(0))
        p = np.concatenate([poses, rng.uniform(-3, 3, size=(n_rob - 1, 3))]) if n_rob > 1 else poses
        reps = 200
        t0 = time.perf_counter()
        for _ in range(reps):
            render_scans(cfg, p, c_xy, c_r, scene, rng, robot_radius=0.17)
        dt = (time.perf_counter() - t0) / reps / n_rob
        print(f"{name:48s} {dt * 1e3:7.3f} ms per scan")


if __name__ == "__main__":
    _benchmark()
