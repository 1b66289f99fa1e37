"""Leg-tracker accuracy and speed on simulated RPLIDAR scans of the crowd world.

Scenario: the reference profile (6 ORCA pedestrians crossing a 4 m circle,
dt 0.25 s), seeds ``SEEDS``; the robot (holonomic, invisible to the
pedestrians) heads for its goal at ``ROBOT_SPEED`` and is pushed away from
pedestrians closer than ``REPULSION_RANGE_M`` (true positions: the robot's
policy is not under test, and driving straight collides within ~5 s in every
seed), until the episode is done. At every world step each pedestrian becomes two 0.12 m legs following
``adapters.sim.gait`` and one 360-beam scan (noise std 0.01 m) is rendered
from the robot pose; the world pose is the tracker's odometry (odom = world).

Evaluation, per scan, against the pedestrians' true centres and velocities
(CLEAR MOT, Bernardin & Stiefelhagen 2008):

* the region of interest is ``EVAL_RADIUS_M`` (3 m) around the robot; every
  confirmed track is matched to every true pedestrian by the Hungarian method
  on Euclidean distance, pairs farther than ``MATCH_THRESHOLD_M`` (0.5 m)
  discarded. Within the region: a pedestrian without a track is a miss (FN),
  a track without a pedestrian a false positive (FP); tracks matched to a
  pedestrian outside the region, and pedestrians outside it, are ignored
  (a "don't care" border, so that crossing 3 m is not an error);
* as CLEAR MOT prescribes, a pedestrian's correspondence from the previous
  scan is kept while that track is still within the threshold; the others
  are matched afresh. An ID switch is a pedestrian in the region matched to
  another track id than the last one it was matched to;
* MOTA = 1 - (FN + FP + IDSW) / GT summed over all scans; RMSE of position
  and velocity over the matched pairs in the region; ID switches per minute of
  simulated time; per-scan time is ``time.perf_counter`` around
  ``LegTracker.update`` only (p50 / p99, ms). Wall time includes whatever
  else the machine runs, so the process CPU time of the same calls
  (``time.process_time``) is reported beside it as ``scan_cpu_ms_*``.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from adapters.sim.gait import advance_phase, initial_phase, leg_circles, leg_positions, walking_heading
from adapters.sim.lidar import LidarConfig, render_scan
from splc_domain.crowd import CrowdWorld, get_profile
from splc_domain.tracking import LegTracker, TrackerConfig
from splc_domain.tracking.mot_metrics import MotTally, score_scan

SEEDS = tuple(range(1000, 1010))
QUICK_SEEDS = tuple(range(1000, 1003))
ROBOT_SPEED = 0.5
REPULSION_RANGE_M = 1.5
REPULSION_GAIN = 2.0


@dataclass
class _Tally(MotTally):
    """CLEAR-MOT counts plus this bench's timings."""

    scan_s: list[float] = field(default_factory=list)
    scan_cpu_s: list[float] = field(default_factory=list)


def _robot_action(world: CrowdWorld) -> np.ndarray:
    """Goal seeking plus linear repulsion from nearby pedestrians, at most 1 m/s."""
    dt = world.config.dt
    to_goal = world.robot_goal - world.robot_position
    dist = float(np.hypot(*to_goal))
    v = to_goal / dist * min(ROBOT_SPEED, dist / dt) if dist > 1e-9 else np.zeros(2)
    away = world.robot_position - world.ped_positions
    d = np.maximum(np.hypot(*away.T), 1e-9)
    near = d < REPULSION_RANGE_M
    push = REPULSION_GAIN * (REPULSION_RANGE_M - d[near]) / REPULSION_RANGE_M
    v = v + (push[:, None] * away[near] / d[near][:, None]).sum(axis=0)
    speed = float(np.hypot(*v))
    return v / speed if speed > 1.0 else v


def _episode(seed: int, config: TrackerConfig, lidar: LidarConfig, tally: _Tally) -> None:
    world = CrowdWorld(get_profile("reference"), seed)
    dt = world.config.dt
    rng = np.random.default_rng(seed)
    tracker = LegTracker(config)
    n = len(world.ped_positions)
    phase = initial_phase(n, rng)
    heading = walking_heading(world.ped_velocities)
    last_id: dict[int, int] = {}
    while True:
        ped_xy, ped_v = world.ped_positions.copy(), world.ped_velocities.copy()
        legs = leg_positions(ped_xy, ped_v, phase, heading)
        circles_xy, circles_r = leg_circles(legs)
        pose = np.array([*world.robot_position, world.robot_theta])
        scan = render_scan(lidar, pose, circles_xy, circles_r, None, rng)
        c0, t0 = time.process_time(), time.perf_counter()
        tracks = tracker.update(scan, lidar.angle_min, lidar.angle_increment, lidar.range_min,
                                lidar.range_max, pose, world.global_time)
        tally.scan_s.append(time.perf_counter() - t0)
        tally.scan_cpu_s.append(time.process_time() - c0)
        score_scan(tally, tracks, ped_xy, ped_v, pose[:2], last_id)
        tally.sim_s += dt
        step = world.step(_robot_action(world))
        heading = walking_heading(world.ped_velocities, heading)
        phase = advance_phase(phase, world.ped_velocities, dt)
        if step.done:
            break


def run(quick: bool = False, config: TrackerConfig | None = None) -> dict[str, float]:
    """Simulate, track and score; figures as in the module docstring."""
    cfg = config or TrackerConfig()
    lidar = LidarConfig(num_beams=360, noise_std=0.01)
    tally = _Tally()
    for seed in QUICK_SEEDS if quick else SEEDS:
        _episode(seed, cfg, lidar, tally)
    ms = np.array(tally.scan_s) * 1e3
    cpu_ms = np.array(tally.scan_cpu_s) * 1e3
    mota = tally.mota
    return {
        "position_rmse_m": float(np.sqrt(np.mean(tally.pos_sq))) if tally.pos_sq else float("nan"),
        "velocity_rmse_mps": float(np.sqrt(np.mean(tally.vel_sq))) if tally.vel_sq else float("nan"),
        "mota": float(mota),
        "id_switches_per_min": tally.idsw / (tally.sim_s / 60.0) if tally.sim_s else float("nan"),
        "scan_ms_p50": float(np.percentile(ms, 50)),
        "scan_ms_p99": float(np.percentile(ms, 99)),
        "scan_cpu_ms_p50": float(np.percentile(cpu_ms, 50)),
        "scan_cpu_ms_p99": float(np.percentile(cpu_ms, 99)),
        "frames": tally.frames,
        "gt_objects": tally.gt,
        "false_negatives": tally.fn,
        "false_positives": tally.fp,
        "id_switches": tally.idsw,
        "episodes": len(QUICK_SEEDS if quick else SEEDS),
        "sim_seconds": tally.sim_s,
    }


if __name__ == "__main__":
    print(run())
