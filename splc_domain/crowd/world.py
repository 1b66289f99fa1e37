"""A single crowd world: a thin, fast wrapper over a one-world CrowdBatch."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .batch import CrowdBatch, Outcome
from .config import CrowdConfig


@dataclass(frozen=True, slots=True)
class WorldStep:
    """Result of one :meth:`CrowdWorld.step` (see :class:`batch.StepResult`)."""

    reward: float
    outcome: Outcome
    danger: bool
    dmin: float
    done: bool


_OUTCOMES = tuple(Outcome)


class CrowdWorld:
    """One crowd world with the same rules and determinism as :class:`CrowdBatch`."""

    def __init__(self, config: CrowdConfig, seed: int = 0) -> None:
        self._batch = CrowdBatch(config, [seed])
        self._action = np.zeros((1, 2))

    @property
    def batch(self) -> CrowdBatch:
        """The underlying one-world batch (e.g. for ``BehaviourPolicy.act``)."""
        return self._batch

    @property
    def config(self) -> CrowdConfig:
        return self._batch.config

    def reset(self, seed: int) -> np.ndarray:
        """Start the episode of ``seed``; returns its first observation (13·N,)."""
        self._batch.reset(0, seed)
        return self.observe()

    def step(self, action: Sequence[float] | np.ndarray, followed: bool = False) -> WorldStep:
        """Apply one action: holonomic (vx, vy) or unicycle (v, omega); ``followed``: see :meth:`follow`."""
        if len(action) != 2:
            raise ValueError(f"action must have 2 components, got {len(action)}")
        a = self._action
        a[0, 0], a[0, 1] = action[0], action[1]
        r = self._batch.step(a, followed)
        return WorldStep(float(r.reward[0]), _OUTCOMES[r.outcome[0]], bool(r.danger[0]),
                         float(r.dmin[0]), bool(r.done[0]))

    def observe(self) -> np.ndarray:
        """(13·N,) float32 robot-centric observation."""
        return self._batch.observe()[0]

    def set_state(self, **state: object) -> None:
        """Hand-built state; keywords as :meth:`CrowdBatch.set_world_state`."""
        self._batch.set_world_state(0, **state)  # type: ignore[arg-type]

    def place_robot(self, position: Sequence[float] | np.ndarray, velocity: Sequence[float] | np.ndarray,
                    theta: float) -> None:
        """Put the robot where something outside the world moved it (an emulated or a real base): position (m),
        world-frame velocity (m/s) and heading (rad). Pedestrians, goal, time and step count are kept."""
        unicycle = self.config.kinematics == "unicycle"
        self._batch.set_world_state(
            0, robot_pos=position, robot_goal=self.robot_goal.copy(), ped_pos=self.ped_positions.copy(),
            ped_goal=self.ped_goals.copy(), robot_vel=velocity, ped_vel=self.ped_velocities.copy(),
            robot_theta=float(theta) % (2 * math.pi) if unicycle else float(theta),  # the world's unicycle wraps to [0, 2pi)
            global_time=self.global_time, step_index=self.step_index)

    def follow(self, position: Sequence[float] | np.ndarray, velocity: Sequence[float] | np.ndarray, theta: float,
               yaw_rate: float = 0.0) -> WorldStep:
        """One step of the world with its robot driven from outside: the robot is placed at ``position`` with
        ``velocity`` and ``theta`` (see :meth:`place_robot`), then stepped along that velocity, so pedestrians
        that see the robot react to where it really is, and the step's outcome is the world's own judgement
        (collision swept over the step, the goal test where the robot will be, the time limit).

        The action is the velocity in the world's kinematics: (vx, vy) holonomic, (forward speed, ``yaw_rate``)
        unicycle. It is stepped as measured: the world's own robot model (action bounds, acceleration, wheels,
        governor) is the base's business, not applied a second time. Between calls the world's robot is an
        estimate; the next call replaces it with the truth."""
        self.place_robot(position, velocity, theta)
        vx, vy = float(velocity[0]), float(velocity[1])
        if self.config.kinematics == "unicycle":
            return self.step((vx * math.cos(theta) + vy * math.sin(theta), yaw_rate), followed=True)
        return self.step((vx, vy), followed=True)

    @property
    def robot_position(self) -> np.ndarray:
        return self._batch.robot_position[0]

    @property
    def robot_velocity(self) -> np.ndarray:
        return self._batch.robot_velocity[0]

    @property
    def robot_theta(self) -> float:
        return float(self._batch.robot_theta[0])

    @property
    def robot_goal(self) -> np.ndarray:
        return self._batch.robot_goal[0]

    @property
    def ped_positions(self) -> np.ndarray:
        return self._batch.ped_positions[0]

    @property
    def ped_velocities(self) -> np.ndarray:
        return self._batch.ped_velocities[0]

    @property
    def ped_goals(self) -> np.ndarray:
        return self._batch.ped_goals[0]

    @property
    def global_time(self) -> float:
        return float(self._batch.global_time[0])

    @property
    def step_index(self) -> int:
        return int(self._batch.step_index[0])

    @property
    def seed(self) -> int:
        return int(self._batch.seeds[0])
