"""The simulated robot behind the robot port: a crowd world stepped in real time.

A stepping thread advances the world every ``dt`` with the newest velocity
command (zero once it is older than ``cmd_timeout_s``, like the Create 3's own
backstop); ``scan()`` renders the LiDAR at the moment it is called, moving every
agent along its current velocity since the last step (exact within a step,
since the world moves agents at constant velocity over ``dt``). Pedestrians
appear to the LiDAR as two swinging legs each.
"""
from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable

import numpy as np

from adapters.sim.gait import DEFAULT_GAIT, GaitConfig, advance_phase, initial_phase, leg_circles, leg_positions, walking_heading
from adapters.sim.geometry import StaticScene
from adapters.sim.lidar import LidarConfig, render_scan
from splc_domain.crowd import CrowdConfig, CrowdWorld, Outcome
from splc_domain.robot_port import OdometryReading, PedestrianReading, RobotPort, ScanReading, Twist2D

EpisodeCallback = Callable[[str, int, int, str, float], None]  # event, episode, seed, outcome, time


class SimRobot(RobotPort):
    def __init__(self, world: CrowdConfig, seeds: Callable[[int], int], lidar: LidarConfig | None = None,
                 scene: StaticScene | None = None, gait: GaitConfig = DEFAULT_GAIT, cmd_timeout_s: float = 0.5,
                 pause_between_episodes_s: float = 1.0, noise_seed: int = 0, on_episode: EpisodeCallback | None = None,
                 speed: float = 1.0) -> None:
        self.cfg, self.seeds, self.scene, self.gait = world, seeds, scene, gait
        self.lidar = lidar or LidarConfig()
        self.cmd_timeout_s, self.pause_s, self.speed = cmd_timeout_s, pause_between_episodes_s, speed
        self.on_episode = on_episode
        self.episode = 0
        self.world = CrowdWorld(world, seeds(0))
        self._rng = np.random.default_rng(noise_seed)
        self._phase = initial_phase(world.num_peds, self._rng)
        self._heading = walking_heading(self.world.ped_velocities)
        self._cmd = Twist2D.zero()
        self._cmd_time = -math.inf
        self._last_action = np.zeros(2)
        self._step_time = time.monotonic()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.steps = 0
        self.wall_contacts = 0
        self.outcomes: dict[str, int] = {}

    def warm_up(self) -> None:
        """Compile the world's kernels on a scratch world, so the first real step does not stall
        the stepping thread (and every reading behind its lock) for seconds on a cold numba cache."""
        scratch = CrowdWorld(self.cfg, self.seeds(0))
        scratch.step(np.zeros(2))
        scratch.observe()

    # -- port -----------------------------------------------------------------------
    def start(self) -> None:
        self._emit("start", "running")
        self._thread = threading.Thread(target=self._run, name="sim-robot", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self.command(Twist2D.zero())
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)

    def command(self, twist: Twist2D) -> None:
        with self._lock:
            self._cmd, self._cmd_time = twist, time.monotonic()

    def odometry(self) -> OdometryReading:
        with self._lock:
            tau = self._since_step()
            x, y, yaw = self._robot_pose(tau)
            vel, act = self.world.robot_velocity.copy(), self._last_action.copy()
        if self.cfg.kinematics == "unicycle":
            vx, vy, wz = float(act[0]), 0.0, float(act[1])
        else:
            c, s = math.cos(yaw), math.sin(yaw)
            vx, vy, wz = c * vel[0] + s * vel[1], -s * vel[0] + c * vel[1], 0.0
        return OdometryReading(time.time(), x, y, yaw, vx, vy, wz)

    def pedestrians(self) -> PedestrianReading:
        with self._lock:
            tau = self._since_step()
            pos = self.world.ped_positions + self.world.ped_velocities * tau
            vel = self.world.ped_velocities.copy()
        n = len(pos)
        return PedestrianReading(time.time(), np.arange(n, dtype=np.int32), pos, vel, np.full(n, self.cfg.ped_radius, dtype=np.float32))

    def scan(self) -> ScanReading:
        with self._lock:
            tau = self._since_step()
            pose = np.array(self._robot_pose(tau))
            ped_pos = self.world.ped_positions + self.world.ped_velocities * tau
            ped_vel = self.world.ped_velocities.copy()
            phase = advance_phase(self._phase, ped_vel, tau, self.gait)
            heading = self._heading
        legs = leg_positions(ped_pos, ped_vel, phase, heading, self.gait)
        xy, r = leg_circles(legs, self.gait)
        ranges = render_scan(self.lidar, pose, xy, r, self.scene, self._rng if self.lidar.noise_std > 0 else None)
        lc = self.lidar
        return ScanReading(time.time(), lc.angle_min, lc.angle_increment, lc.range_min, lc.range_max, lc.scan_time, ranges)

    def goal(self) -> tuple[float, float, float]:
        g = self.world.robot_goal
        return float(g[0]), float(g[1]), float(self.cfg.robot_radius)

    # -- stepping -------------------------------------------------------------------
    def _since_step(self) -> float:
        return min(max(time.monotonic() - self._step_time, 0.0) * self.speed, self.cfg.dt)

    def _robot_pose(self, tau: float) -> tuple[float, float, float]:
        p, v = self.world.robot_position, self.world.robot_velocity
        return float(p[0] + v[0] * tau), float(p[1] + v[1] * tau), float(self.world.robot_theta)

    def _action(self) -> np.ndarray:
        cmd = self._cmd if time.monotonic() - self._cmd_time <= self.cmd_timeout_s else Twist2D.zero()
        if self.cfg.kinematics == "unicycle":
            return np.array([cmd.linear_x, cmd.angular_z])
        yaw = float(self.world.robot_theta)
        c, s = math.cos(yaw), math.sin(yaw)
        return np.array([c * cmd.linear_x - s * cmd.linear_y, s * cmd.linear_x + c * cmd.linear_y])

    def _run(self) -> None:
        period = self.cfg.dt / self.speed
        next_t = time.monotonic() + period
        while not self._stop.wait(max(0.0, next_t - time.monotonic())):
            next_t += period
            with self._lock:
                action = self._action()
                result = self.world.step(action)
                self._last_action = action
                self._phase = advance_phase(self._phase, self.world.ped_velocities, self.cfg.dt, self.gait)
                self._heading = walking_heading(self.world.ped_velocities, self._heading, self.gait)
                self._step_time = time.monotonic()
                self.steps += 1
                if self.scene is not None and self.scene.touches(tuple(self.world.robot_position), self.cfg.robot_radius):
                    self.wall_contacts += 1
            if result.done:
                name = Outcome(int(result.outcome)).name.lower()
                self.outcomes[name] = self.outcomes.get(name, 0) + 1
                self._emit("end", name)
                if self._stop.wait(self.pause_s):
                    return
                with self._lock:
                    self.episode += 1
                    self.world.reset(self.seeds(self.episode))
                    self._step_time = time.monotonic()
                self._emit("start", "running")
                next_t = time.monotonic() + period

    def _emit(self, event: str, outcome: str) -> None:
        if self.on_episode is not None:
            self.on_episode(event, self.episode, self.seeds(self.episode), outcome, float(self.world.global_time))
