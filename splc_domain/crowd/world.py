"""A single crowd world: a thin, fast wrapper over a one-world CrowdBatch."""

from __future__ import annotations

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

    def step(self, action: Sequence[float] | np.ndarray) -> WorldStep:
        """Apply one action: holonomic (vx, vy) or unicycle (v, omega)."""
        if len(action) != 2:
            raise ValueError(f"action must have 2 components, got {len(action)}")
        a = self._action
        a[0, 0], a[0, 1] = action[0], action[1]
        r = self._batch.step(a)
        return WorldStep(float(r.reward[0]), _OUTCOMES[r.outcome[0]], bool(r.danger[0]),
                         float(r.dmin[0]), bool(r.done[0]))

    def observe(self) -> np.ndarray:
        """(13·N,) float32 robot-centric observation."""
        return self._batch.observe()[0]

    def set_state(self, **state: object) -> None:
        """Hand-built state; keywords as :meth:`CrowdBatch.set_world_state`."""
        self._batch.set_world_state(0, **state)  # type: ignore[arg-type]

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
