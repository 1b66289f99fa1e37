"""LiDAR scans of lockstep worlds: the same numbers as the realtime simulator's renderer.

``render_world_scans`` (vectorised over worlds) against ``render_scan`` (one
robot at a time, what ``SimRobot.scan`` calls), and ``WorldScanner`` (the
lockstep simulator's gait state) against ``SimRobot`` itself on the same state.
"""
from __future__ import annotations

import copy

import numpy as np
import pytest

from adapters.sim.gait import DEFAULT_GAIT, advance_phase, leg_positions, walking_heading
from adapters.sim.lidar import LidarConfig, render_scan, render_world_scans, sensor_pose
from adapters.sim.robot import SimRobot
from adapters.sim.world_scans import WorldScanner
from splc_domain.crowd import CrowdBatch, get_profile

pytestmark = pytest.mark.unit


def random_worlds(rng: np.random.Generator, b: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    poses = np.column_stack([rng.uniform(-4, 4, (b, 2)), rng.uniform(-np.pi, np.pi, b)])
    ped = rng.uniform(-4, 4, (b, n, 2))
    vel = rng.normal(0, 1, (b, n, 2))
    legs = leg_positions(ped.reshape(-1, 2), vel.reshape(-1, 2), rng.uniform(0, 2 * np.pi, b * n)).reshape(b, 2 * n, 2)
    return poses, legs


@pytest.mark.parametrize("noise", [0.0, 0.01])
@pytest.mark.parametrize("mount", [(0.0, 0.0, 0.0), (0.1, -0.05, 0.3)])
def test_batched_render_equals_render_scan_per_robot(noise: float, mount: tuple[float, float, float]) -> None:
    cfg = LidarConfig(noise_std=noise, mount=mount, range_max=6.0)  # short range: some legs out of it
    poses, legs = random_worlds(np.random.default_rng(3), 64, 6)
    legs[0, 3] = sensor_pose(cfg, poses[0])[:2] + 0.01  # robot 0's laser inside a leg: blinded
    radii = np.full(legs.shape[:2], DEFAULT_GAIT.leg_radius)
    rngs = [np.random.default_rng(k) for k in range(len(poses))] if noise else None
    got = render_world_scans(cfg, poses, legs, radii, rngs)
    want = np.stack([render_scan(cfg, poses[k], legs[k], radii[k], None, np.random.default_rng(k) if noise else None)
                     for k in range(len(poses))])
    assert got.dtype == np.float32 and got.shape == (64, cfg.num_beams)
    assert np.array_equal(got, want)
    assert not np.isfinite(got[0]).any()  # blinded: every reading below range_min
    assert np.isfinite(got[1:]).sum() > 64 * 8  # and the others do see legs


def test_batched_render_without_circles_sees_nothing() -> None:
    got = render_world_scans(LidarConfig(noise_std=0.0), np.zeros((3, 3)), np.zeros((3, 0, 2)), np.zeros((3, 0)), None)
    assert got.shape == (3, 360) and np.isinf(got).all()


def test_noisy_batch_needs_one_rng_per_robot() -> None:
    with pytest.raises(ValueError, match="rng"):
        render_world_scans(LidarConfig(), np.zeros((2, 3)), np.zeros((2, 1, 2)) + 1.0, np.full((2, 1), 0.06), None)


def test_lockstep_scanner_renders_what_the_realtime_robot_renders() -> None:
    """Same world state, gait phases and noise stream: WorldScanner's scan equals SimRobot.scan()."""
    world = get_profile("reference")
    robot = SimRobot(world, lambda k: 1000 + k, LidarConfig(noise_std=0.01), noise_seed=5)
    robot._since_step = lambda: 0.0  # type: ignore[method-assign]  # the scan at the step instant, as in lockstep
    scanner = WorldScanner(1, world.num_peds, LidarConfig(noise_std=0.01))
    scanner.phase[0], scanner.heading[0] = robot._phase, robot._heading
    scanner.rngs[0] = copy.deepcopy(robot._rng)
    rows = np.array([0])
    for step in range(12):
        w = robot.world
        if step:  # SimRobot._run's update after a step, and the scanner's
            w.step(np.array([0.0, 0.6]))
            robot._phase = advance_phase(robot._phase, w.ped_velocities, world.dt, robot.gait)
            robot._heading = walking_heading(w.ped_velocities, robot._heading, robot.gait)
            scanner.advance(w.ped_velocities[None], world.dt)
        pose = np.array([[*w.robot_position, w.robot_theta]])
        mine = scanner.render(rows, pose, w.ped_positions[None], w.ped_velocities[None])[0]
        theirs = robot.scan().ranges
        assert np.array_equal(mine, theirs), f"step {step}"
    assert np.isfinite(mine).sum() >= 6


def test_an_episodes_scans_do_not_depend_on_its_slot_or_batch() -> None:
    world = get_profile("reference")

    def scans(slots: int, slot: int) -> list[np.ndarray]:
        batch = CrowdBatch(world, [0] * slots)
        sc = WorldScanner(slots, world.num_peds, LidarConfig())
        for k in range(slots):
            batch.reset(k, 1000 + (k != slot) * (7 + k))
            sc.reset(k, int(batch.seeds[k]), batch.ped_velocities[k])
        out = []
        rows = np.arange(slots)
        for _ in range(8):
            pose = np.column_stack([batch.robot_position, batch.robot_theta])
            out.append(sc.render(rows, pose, batch.ped_positions, batch.ped_velocities)[slot])
            batch.step(np.tile([0.0, 0.5], (slots, 1)))
            sc.advance(batch.ped_velocities, world.dt)
        return out

    a, b = scans(1, 0), scans(5, 3)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))


def test_dropout_blanks_that_share_of_the_beams_and_nothing_at_zero() -> None:
    poses, legs = random_worlds(np.random.default_rng(5), 64, 6)
    radii = np.full(legs.shape[:2], DEFAULT_GAIT.leg_radius)
    rngs = lambda: [np.random.default_rng(k) for k in range(len(poses))]  # noqa: E731
    plain = render_world_scans(LidarConfig(noise_std=0.01), poses, legs, radii, rngs())
    same = render_world_scans(LidarConfig(noise_std=0.01, dropout=0.0), poses, legs, radii, rngs())
    harsh = render_world_scans(LidarConfig(noise_std=0.01, dropout=0.1), poses, legs, radii, rngs())
    assert np.array_equal(plain, same, equal_nan=True)
    hits = np.isfinite(plain)
    assert np.isfinite(harsh).sum() / hits.sum() == pytest.approx(0.9, abs=0.02)
    assert np.all(np.isinf(harsh[~hits]))
    kept = np.isfinite(harsh)
    assert np.array_equal(harsh[kept], plain[kept])  # a beam that still reads reads the same range
    one = render_scan(LidarConfig(noise_std=0.01, dropout=0.1), poses[0], legs[0], radii[0], None, np.random.default_rng(0))
    assert np.array_equal(one, harsh[0], equal_nan=True)
    with pytest.raises(ValueError, match="dropout"):
        LidarConfig(dropout=1.0)
