"""Circle-crossing scenario sampling, draw for draw as CrowdNav does it.

Randomness comes from ``numpy.random.RandomState(seed)``: the legacy MT19937
stream that the reference's ``np.random.seed(seed)`` sets up. The same seed
therefore gives exactly the reference's pedestrian starts (test seeds
1000-1499 reproduce the reference test scenes). A RandomState object is local
to one world; no global RNG is touched.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .config import CrowdConfig

MAX_START_TRIES = 10_000
"""Tries per pedestrian before giving up; CrowdNav loops forever, we raise."""

MAX_GOAL_TRIES = 1_000
"""New-goal resampling cap in dynamic mode; the last draw is kept after it."""


def episode_rng(seed: int, rng: np.random.RandomState | None = None) -> np.random.RandomState:
    """The per-episode stream, equal to the reference's ``np.random.seed(seed)``.

    Reseeding an existing RandomState (``rng``) is ~100x cheaper than building one.
    """
    if rng is None:
        return np.random.RandomState(seed)
    rng.seed(seed)
    return rng


@njit(cache=True)
def _circle_starts(u, n, radius, v_pref, robot_start, robot_goal, d_robot, d_ped, pos, goal):
    # Rejection sampling over the uniform block ``u`` (3 draws per try, as
    # generate_circle_crossing_human); returns draws used, or -1 if u ran out.
    k = 0
    for i in range(n):
        while True:
            if k + 3 > u.shape[0]:
                return -1
            angle = u[k] * math.pi * 2
            px = radius * math.cos(angle) + (u[k + 1] - 0.5) * v_pref
            py = radius * math.sin(angle) + (u[k + 2] - 0.5) * v_pref
            k += 3
            bad = (math.sqrt((px - robot_start[0]) ** 2 + (py - robot_start[1]) ** 2) < d_robot
                   or math.sqrt((px - robot_goal[0]) ** 2 + (py - robot_goal[1]) ** 2) < d_robot)
            j = 0
            while not bad and j < i:
                bad = (math.sqrt((px - pos[j, 0]) ** 2 + (py - pos[j, 1]) ** 2) < d_ped
                       or math.sqrt((px - goal[j, 0]) ** 2 + (py - goal[j, 1]) ** 2) < d_ped)
                j += 1
            if not bad:
                break
        pos[i, 0] = px
        pos[i, 1] = py
        goal[i, 0] = -px
        goal[i, 1] = -py
    return k


def sample_circle_crossing(
    cfg: CrowdConfig, rng: np.random.RandomState
) -> tuple[np.ndarray, np.ndarray, int]:
    """Pedestrian starts and antipodal goals for one episode.

    Start = R(cos a, sin a) + (U - 0.5)·v_pref per axis, redrawn while it lies
    within r + r_other + discomfort_dist of any earlier agent's position or
    goal (robot first, then pedestrians). Uniforms are taken from ``rng`` in
    blocks, so ``rng`` ends up past the draws actually used.

    Returns:
        (positions (N, 2), goals (N, 2), number of uniform draws used).
    """
    n = cfg.num_peds
    pos = np.zeros((n, 2), dtype=np.float64)
    goal = np.zeros((n, 2), dtype=np.float64)
    start = np.array(cfg.robot_start_xy)
    end = np.array(cfg.robot_goal_xy)
    d_robot = cfg.ped_radius + cfg.robot_radius + cfg.discomfort_dist
    d_ped = 2 * cfg.ped_radius + cfg.discomfort_dist
    block = 12 * n
    u = rng.random_sample(block)
    while True:
        used = _circle_starts(u, n, float(cfg.circle_radius), float(cfg.ped_v_pref), start, end,
                              d_robot, d_ped, pos, goal)
        if used >= 0:
            return pos, goal, used
        if u.shape[0] >= 3 * MAX_START_TRIES * n:
            raise RuntimeError(
                f"num_peds={n}: no free start found on a circle of radius {cfg.circle_radius}")
        u = np.concatenate([u, rng.random_sample(u.shape[0])])  # same stream, longer prefix


def _draw_circle_point(cfg: CrowdConfig, rng: np.random.RandomState) -> tuple[float, float]:
    # Same three draws, same order, as a start.
    angle = rng.random_sample() * math.pi * 2
    nx = (rng.random_sample() - 0.5) * cfg.ped_v_pref
    ny = (rng.random_sample() - 0.5) * cfg.ped_v_pref
    return cfg.circle_radius * math.cos(angle) + nx, cfg.circle_radius * math.sin(angle) + ny


def _too_close(px: float, py: float, ox: float, oy: float, min_dist: float) -> bool:
    return math.sqrt((px - ox) ** 2 + (py - oy) ** 2) < min_dist


def sample_new_goal(
    cfg: CrowdConfig,
    rng: np.random.RandomState,
    index: int,
    robot_pos: np.ndarray,
    robot_goal: np.ndarray,
    ped_pos: np.ndarray,
    ped_goal: np.ndarray,
) -> tuple[float, float]:
    """A fresh goal for pedestrian ``index`` (dynamic-goal mode).

    Rule (ours; the paper gives none): a new point on the circle drawn like a
    start (uniform angle, U[-0.5, 0.5]·v_pref jitter per axis), redrawn while
    within r + r_other + discomfort_dist of the robot's position or goal, any
    pedestrian's position (its own included, so the goal is not reached at
    once) or another pedestrian's goal. After MAX_GOAL_TRIES the last draw is
    kept so a step never stalls.
    """
    d_robot = cfg.ped_radius + cfg.robot_radius + cfg.discomfort_dist
    d_ped = 2 * cfg.ped_radius + cfg.discomfort_dist
    n = ped_pos.shape[0]
    px = py = 0.0
    for _ in range(MAX_GOAL_TRIES):
        px, py = _draw_circle_point(cfg, rng)
        bad = _too_close(px, py, robot_pos[0], robot_pos[1], d_robot) or _too_close(
            px, py, robot_goal[0], robot_goal[1], d_robot)
        j = 0
        while not bad and j < n:
            bad = _too_close(px, py, ped_pos[j, 0], ped_pos[j, 1], d_ped) or (
                j != index and _too_close(px, py, ped_goal[j, 0], ped_goal[j, 1], d_ped))
            j += 1
        if not bad:
            break
    return px, py
