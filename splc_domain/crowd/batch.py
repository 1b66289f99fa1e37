"""B independent crowd worlds stepped together (the simulator's core object)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from . import kernels
from .config import CrowdConfig
from .scenario import episode_rng, sample_circle_crossing, sample_new_goal
from .seeds import check_seed


class Outcome(IntEnum):
    """How a step ended (CrowdNav's info classes; Danger is a separate flag)."""

    RUNNING = kernels.RUNNING
    SUCCESS = kernels.SUCCESS
    COLLISION = kernels.COLLISION
    TIMEOUT = kernels.TIMEOUT


@dataclass(frozen=True, slots=True)
class StepResult:
    """Per-world result of one batched step (fresh arrays, owned by the caller).

    reward: (B,) float64 environment reward.
    outcome: (B,) int8 :class:`Outcome` codes.
    danger: (B,) bool, True exactly where the reference reports ``Danger``
        (running, no collision, dmin < discomfort_dist).
    dmin: (B,) float64 smallest robot-pedestrian boundary distance swept over
        the step (negative on collision).
    done: (B,) bool, outcome != RUNNING.
    """

    reward: np.ndarray
    outcome: np.ndarray
    danger: np.ndarray
    dmin: np.ndarray
    done: np.ndarray


def _read_only(a: np.ndarray) -> np.ndarray:
    v = a.view()
    v.flags.writeable = False
    return v


class CrowdBatch:
    """B crowd worlds sharing one :class:`CrowdConfig`.

    Every episode is a pure function of its seed (and the robot's actions).
    Finished worlds are not reset automatically: the caller calls
    :meth:`reset` (stepping a finished world just continues the simulation,
    as the reference env would).
    """

    def __init__(self, config: CrowdConfig, seeds: Sequence[int]) -> None:
        seeds = list(seeds)
        if not seeds:
            raise ValueError("seeds must name at least one world")
        self._cfg = config
        self._prm = kernels.pack_params(config)
        self._follow_prm = kernels.follow_params(config)
        b, n = len(seeds), config.num_peds
        self._robot_pos = np.zeros((b, 2))
        self._robot_vel = np.zeros((b, 2))
        self._robot_theta = np.zeros(b)
        self._robot_goal = np.zeros((b, 2))
        self._ped_pos = np.zeros((b, n, 2))
        self._ped_vel = np.zeros((b, n, 2))
        self._ped_goal = np.zeros((b, n, 2))
        self._time = np.zeros(b)
        self._step = np.zeros(b, dtype=np.int64)
        self._seeds = np.zeros(b, dtype=np.int64)
        self._reset_count = np.zeros(b, dtype=np.int64)
        self._reset_draws = np.zeros(b, dtype=np.int64)
        self._at_goal = np.zeros((b, n), dtype=np.bool_)
        self._rngs = [np.random.RandomState(0) for _ in range(b)]
        self._dynamic = config.goal_mode == "dynamic"
        self._views = {name: _read_only(getattr(self, "_" + name)) for name in (
            "robot_pos", "robot_vel", "robot_theta", "robot_goal", "ped_pos", "ped_vel",
            "ped_goal", "time", "step", "seeds", "reset_count", "reset_draws")}
        for i, s in enumerate(seeds):
            self.reset(i, s)

    # ----------------------------------------------------------------- episodes
    def reset(self, index: int, seed: int) -> None:
        """Start a new episode in world ``index`` from ``seed``."""
        seed = check_seed(seed)
        cfg = self._cfg
        rng = episode_rng(seed, self._rngs[index])
        pos, goal, draws = sample_circle_crossing(cfg, rng)
        self._robot_pos[index] = cfg.robot_start_xy
        self._robot_vel[index] = 0.0
        self._robot_theta[index] = cfg.robot_heading
        self._robot_goal[index] = cfg.robot_goal_xy
        self._ped_pos[index] = pos
        self._ped_vel[index] = 0.0
        self._ped_goal[index] = goal
        self._time[index] = 0.0
        self._step[index] = 0
        self._seeds[index] = seed
        self._reset_count[index] += 1
        self._reset_draws[index] = draws

    def step(self, actions: np.ndarray, followed: bool = False) -> StepResult:
        """Apply one action per world, (B, 2): holonomic (vx, vy) or unicycle (v, omega).

        Actions are clamped to the action bounds; non-finite actions raise. ``followed``: the actions are
        a base's measured velocities, stepped as they are (:func:`kernels.follow_params`).
        """
        a = np.ascontiguousarray(actions, dtype=np.float64)
        b = self._time.shape[0]
        if a.shape != (b, 2):
            raise ValueError(f"actions must have shape ({b}, 2), got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError("actions must be finite")
        reward = np.empty(b)
        outcome = np.empty(b, dtype=np.int8)
        danger = np.empty(b, dtype=np.bool_)
        dmin = np.empty(b)
        n_at_goal = kernels.step_worlds(
            self._follow_prm if followed else self._prm, a, self._robot_pos, self._robot_vel, self._robot_theta, self._robot_goal,
            self._ped_pos, self._ped_vel, self._ped_goal, self._time, self._step,
            reward, outcome, danger, dmin, self._at_goal)
        if n_at_goal and self._dynamic:
            self._regoal()
        return StepResult(reward, outcome, danger, dmin, outcome != kernels.RUNNING)

    def _regoal(self) -> None:
        # Row-major order keeps the draws of each world's stream deterministic.
        for w, i in np.argwhere(self._at_goal):
            self._ped_goal[w, i] = sample_new_goal(
                self._cfg, self._rngs[w], int(i), self._robot_pos[w], self._robot_goal[w],
                self._ped_pos[w], self._ped_goal[w])

    def observe(self, out: np.ndarray | None = None) -> np.ndarray:
        """(B, 13·N) float32 robot-centric observations (written into ``out`` if given)."""
        b = self._time.shape[0]
        buf = np.empty((b, self._cfg.obs_dim), dtype=np.float64)
        kernels.observe_worlds(self._prm, self._robot_pos, self._robot_vel, self._robot_theta,
                               self._robot_goal, self._ped_pos, self._ped_vel, buf)
        if out is None:
            return buf.astype(np.float32)
        out[...] = buf
        return out

    def set_world_state(
        self,
        index: int,
        *,
        robot_pos: Sequence[float] | np.ndarray,
        robot_goal: Sequence[float] | np.ndarray,
        ped_pos: np.ndarray,
        ped_goal: np.ndarray,
        robot_vel: Sequence[float] | np.ndarray = (0.0, 0.0),
        robot_theta: float | None = None,
        ped_vel: np.ndarray | None = None,
        global_time: float = 0.0,
        step_index: int = 0,
    ) -> None:
        """Overwrite world ``index`` with a hand-built state (tests, replays).

        The world's dynamic-goal stream is kept from its last reset.
        """
        n = self._cfg.num_peds
        pp = np.asarray(ped_pos, dtype=np.float64)
        pg = np.asarray(ped_goal, dtype=np.float64)
        pv = np.zeros((n, 2)) if ped_vel is None else np.asarray(ped_vel, dtype=np.float64)
        for name, arr in (("ped_pos", pp), ("ped_goal", pg), ("ped_vel", pv)):
            if arr.shape != (n, 2):
                raise ValueError(f"{name} must have shape ({n}, 2), got {arr.shape}")
        self._robot_pos[index] = robot_pos
        self._robot_goal[index] = robot_goal
        self._robot_vel[index] = robot_vel
        self._robot_theta[index] = self._cfg.robot_heading if robot_theta is None else robot_theta
        self._ped_pos[index] = pp
        self._ped_goal[index] = pg
        self._ped_vel[index] = pv
        self._time[index] = global_time
        self._step[index] = step_index

    # ---------------------------------------------------------------- accessors
    @property
    def config(self) -> CrowdConfig:
        return self._cfg

    @property
    def num_worlds(self) -> int:
        return int(self._time.shape[0])

    @property
    def robot_position(self) -> np.ndarray:
        """(B, 2) read-only view, m."""
        return self._views["robot_pos"]

    @property
    def robot_velocity(self) -> np.ndarray:
        """(B, 2) read-only view: last executed velocity in the world frame, m/s."""
        return self._views["robot_vel"]

    @property
    def robot_theta(self) -> np.ndarray:
        """(B,) read-only view: heading, rad (unicycle: wrapped to [0, 2pi))."""
        return self._views["robot_theta"]

    @property
    def robot_goal(self) -> np.ndarray:
        """(B, 2) read-only view, m."""
        return self._views["robot_goal"]

    @property
    def ped_positions(self) -> np.ndarray:
        """(B, N, 2) read-only view, m."""
        return self._views["ped_pos"]

    @property
    def ped_velocities(self) -> np.ndarray:
        """(B, N, 2) read-only view, m/s."""
        return self._views["ped_vel"]

    @property
    def ped_goals(self) -> np.ndarray:
        """(B, N, 2) read-only view, m."""
        return self._views["ped_goal"]

    @property
    def global_time(self) -> np.ndarray:
        """(B,) read-only view: simulated seconds since reset."""
        return self._views["time"]

    @property
    def step_index(self) -> np.ndarray:
        """(B,) read-only view: steps since reset."""
        return self._views["step"]

    @property
    def seeds(self) -> np.ndarray:
        """(B,) read-only view: seed of each world's current episode."""
        return self._views["seeds"]

    @property
    def reset_count(self) -> np.ndarray:
        """(B,) read-only view: resets so far per world (changes at every reset)."""
        return self._views["reset_count"]

    @property
    def reset_draws(self) -> np.ndarray:
        """(B,) read-only view: uniform draws the scenario took from the episode stream."""
        return self._views["reset_draws"]
