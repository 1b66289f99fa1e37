"""The handcrafted reward (HR) baseline of Mun et al. (PaS_CrowdNav ``calc_reward``).

Per transition, the first branch that applies, in this order:

=========  ===================================  ==========================================
branch     condition                            reward
=========  ===================================  ==========================================
TIMEOUT    the step timed out                   0 (``timeout_reward``; PaS: None -> 0)
COLLISION  the step ended in a collision        -5
GOAL       the step reached the goal            +10
DISCOMFORT d_min < 0.25 m                       (d_min - 0.25) * 10 * dt, dt = 0.25 s
                                                (down to -0.625 per step)
PROGRESS   otherwise                            2 * (d_prev - d_t): potential difference,
                                                Phi = -(distance to goal)
=========  ===================================  ==========================================

Choices for the SPLC dataset:

* The outcome flags are the dataset's (``timeout``, ``collision``,
  ``success`` per transition), evaluated on the result of the step, so the
  reward is the reward of that action. (PaS's own code computes them on the
  state before moving the robot, a one-step lag it does not matter to mimic
  here.) The priority makes a timeout step worth 0 even if it also collided.
* d_min is SPLC's env clearance along the step (the minimum over
  pedestrians of the closest boundary distance while sweeping the relative
  motion over dt), because that is what the dataset stores. PaS uses the
  centre distance minus the radii at one instant. inf (no pedestrian near)
  means no discomfort; NaN is rejected.
* ``potential="per_step"`` (default) uses d_prev = the goal distance before
  this step, i.e. every step's own progress: a Markovian per-transition
  reward. ``potential="pas"`` follows PaS exactly: Phi is only updated on
  PROGRESS steps (and reset to the initial distance at an episode start), so
  the first progress step after discomfort steps collects their progress
  too; it needs the episode ids.
* ``unicycle=True`` adds PaS's TurtleBot terms to every branch:
  -2 * omega^2 and -2 * |v| when v < 0, with actions (v, omega). PaS's
  holonomic heading term (-2 |atan2(vy, vx) - theta|) is not included: SPLC's
  holonomic robot has no meaningful heading.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

__all__ = ["HRBranch", "HRParams", "handcrafted_branches", "handcrafted_rewards"]

POTENTIAL_MODES = ("per_step", "pas")


class HRBranch(IntEnum):
    TIMEOUT = 0
    COLLISION = 1
    GOAL = 2
    DISCOMFORT = 3
    PROGRESS = 4


@dataclass(frozen=True, slots=True)
class HRParams:
    """Constants of the HR reward (defaults: PaS_CrowdNav ``config.py``)."""

    success_reward: float = 10.0
    collision_penalty: float = -5.0
    timeout_reward: float = 0.0
    discomfort_dist: float = 0.25
    discomfort_factor: float = 10.0
    dt: float = 0.25
    progress_factor: float = 2.0
    potential: str = "per_step"
    unicycle: bool = False
    spin_factor: float = 2.0
    backward_factor: float = 2.0

    def __post_init__(self) -> None:
        for name in ("success_reward", "collision_penalty", "timeout_reward", "discomfort_dist", "discomfort_factor",
                     "dt", "progress_factor", "spin_factor", "backward_factor"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"{name} must be a finite number, got {v!r}")
        if self.dt <= 0:
            raise ValueError("dt must be > 0")
        if self.potential not in POTENTIAL_MODES:
            raise ValueError(f"potential must be one of {POTENTIAL_MODES}, got {self.potential!r}")


def _vec(name: str, a: object, n: int | None, dtype: type) -> np.ndarray:
    arr = np.asarray(a)
    if arr.ndim != 1 or (n is not None and arr.shape[0] != n):
        raise ValueError(f"{name} must have shape ({n if n is not None else 'N'},), got {arr.shape}")
    return arr.astype(dtype)


def handcrafted_branches(dmin: object, collision: object, success: object, timeout: object,
                         params: HRParams = HRParams()) -> np.ndarray:
    """(N,) int8 :class:`HRBranch` code of every transition."""
    d = _vec("dmin", dmin, None, np.float64)
    n = d.shape[0]
    if np.any(np.isnan(d)):
        raise ValueError("dmin must not be NaN (use inf for 'no pedestrian near')")
    col = _vec("collision", collision, n, bool)
    suc = _vec("success", success, n, bool)
    tim = _vec("timeout", timeout, n, bool)
    branch = np.full(n, HRBranch.PROGRESS, dtype=np.int8)
    branch[d < params.discomfort_dist] = HRBranch.DISCOMFORT
    branch[suc] = HRBranch.GOAL
    branch[col] = HRBranch.COLLISION
    branch[tim] = HRBranch.TIMEOUT
    return branch


def _pas_previous_distance(goal_dist_before: np.ndarray, goal_dist_after: np.ndarray, progress: np.ndarray,
                           episode: np.ndarray) -> np.ndarray:
    """d_prev under PaS's rule: the distance after the latest earlier PROGRESS
    step of the same episode, or the episode's initial distance if none."""
    n = progress.shape[0]
    idx = np.arange(n, dtype=np.int64)
    new_ep = np.ones(n, dtype=bool)
    new_ep[1:] = episode[1:] != episode[:-1]
    ep_start = np.maximum.accumulate(np.where(new_ep, idx, 0))
    last_incl = np.maximum.accumulate(np.where(progress, idx, -1))
    last_excl = np.full(n, -1, dtype=np.int64)
    last_excl[1:] = last_incl[:-1]
    use_anchor = last_excl >= ep_start
    return np.where(use_anchor, goal_dist_after[np.maximum(last_excl, 0)], goal_dist_before[ep_start])


def handcrafted_rewards(goal_dist_before: object, goal_dist_after: object, dmin: object, collision: object,
                        success: object, timeout: object, *, params: HRParams = HRParams(),
                        actions: object | None = None, episode: object | None = None) -> np.ndarray:
    """(N,) float64 HR reward of every transition (see the module docstring).

    ``goal_dist_before`` / ``goal_dist_after``: the robot's distance to the
    goal before / after each step (``StepArrays.goal_dist_before`` /
    ``goal_dist_after``). ``actions`` (N, 2) = (v, omega) is required when
    ``params.unicycle``; ``episode`` (N,) ids, contiguous per episode, when
    ``params.potential == "pas"``.
    """
    before = _vec("goal_dist_before", goal_dist_before, None, np.float64)
    n = before.shape[0]
    after = _vec("goal_dist_after", goal_dist_after, n, np.float64)
    branch = handcrafted_branches(_vec("dmin", dmin, n, np.float64), collision, success, timeout, params)
    d = np.asarray(dmin, dtype=np.float64)
    progress = branch == HRBranch.PROGRESS

    if params.potential == "pas":
        if episode is None:
            raise ValueError("potential='pas' needs the episode ids")
        ep = _vec("episode", episode, n, np.int64)
        prev = _pas_previous_distance(before, after, progress, ep)
    else:
        prev = before

    r = np.zeros(n, dtype=np.float64)
    r[progress] = params.progress_factor * (prev[progress] - after[progress])
    disc = branch == HRBranch.DISCOMFORT
    r[disc] = (d[disc] - params.discomfort_dist) * params.discomfort_factor * params.dt
    r[branch == HRBranch.GOAL] = params.success_reward
    r[branch == HRBranch.COLLISION] = params.collision_penalty
    r[branch == HRBranch.TIMEOUT] = params.timeout_reward

    if params.unicycle:
        if actions is None:
            raise ValueError("unicycle=True needs the actions (v, omega)")
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (n, 2):
            raise ValueError(f"actions must have shape ({n}, 2), got {a.shape}")
        v, omega = a[:, 0], a[:, 1]
        r = r - params.spin_factor * omega ** 2 - params.backward_factor * np.where(v < 0, np.abs(v), 0.0)
    return r
