"""Short end-to-end run: crowd world -> gait legs -> simulated RPLIDAR scans -> tracker.

Looser than the bench targets (services/bench/tracker_bench.py), on other seeds.
"""
from __future__ import annotations

import numpy as np
import pytest

from adapters.sim.gait import advance_phase, initial_phase, leg_circles, leg_positions, walking_heading
from adapters.sim.lidar import LidarConfig, render_scan
from splc_domain.crowd import CrowdWorld, get_profile
from splc_domain.tracking import LegTracker

pytestmark = pytest.mark.unit


def run_episode(seed: int, steps: int = 60) -> tuple[list[float], list[float], int, int, int]:
    """(position errors, velocity errors, GT count, misses, false tracks) within 3 m."""
    world = CrowdWorld(get_profile("reference"), seed)
    lidar = LidarConfig(noise_std=0.01)
    rng = np.random.default_rng(seed)
    tracker = LegTracker()
    phase = initial_phase(len(world.ped_positions), rng)
    heading = walking_heading(world.ped_velocities)
    pos_err: list[float] = []
    vel_err: list[float] = []
    gt = miss = false = 0
    for _ in range(steps):
        ped, vel = world.ped_positions.copy(), world.ped_velocities.copy()
        xy, r = leg_circles(leg_positions(ped, vel, phase, heading))
        pose = np.array([*world.robot_position, world.robot_theta])
        ranges = render_scan(lidar, pose, xy, r, None, rng)
        tracks = tracker.update(ranges, lidar.angle_min, lidar.angle_increment, lidar.range_min,
                                lidar.range_max, pose, world.global_time)
        t_xy = np.array([t.position for t in tracks]).reshape(-1, 2)
        for g in np.flatnonzero(np.hypot(*(ped - pose[:2]).T) <= 3.0):
            gt += 1
            d = np.hypot(*(t_xy - ped[g]).T) if len(t_xy) else np.array([np.inf])
            k = int(np.argmin(d))
            if d[k] > 0.5:
                miss += 1
                continue
            pos_err.append(float(d[k]))
            vel_err.append(float(np.hypot(*(tracks[k].velocity - vel[g]))))
        for p in t_xy:
            if np.hypot(*(p - pose[:2])) <= 3.0 and np.hypot(*(ped - p).T).min() > 0.5:
                false += 1
        # Robot stands still for the first half, then creeps towards its goal.
        action = np.zeros(2) if world.step_index < steps // 2 else np.array([0.0, 0.3])
        done = world.step(action).done
        heading = walking_heading(world.ped_velocities, heading)
        phase = advance_phase(phase, world.ped_velocities, world.config.dt)
        if done:
            break
    return pos_err, vel_err, gt, miss, false


def test_tracks_the_simulated_crowd_within_3_m() -> None:
    pos: list[float] = []
    vel: list[float] = []
    gt = miss = false = 0
    for seed in (3001, 3002):
        p, v, g, m, f = run_episode(seed)
        pos += p
        vel += v
        gt, miss, false = gt + g, miss + m, false + f
    assert gt > 100
    assert np.sqrt(np.mean(np.square(pos))) < 0.15
    assert np.sqrt(np.mean(np.square(vel))) < 0.4
    assert 1.0 - (miss + false) / gt > 0.7
