"""A segment of an offline dataset as the labelling page draws it, in world coordinates.

A segment of L transitions gives L + 1 states: the rows' observations and the next
observation of the last row. Pedestrians are recovered from the robot-centric observation
(:func:`splc_domain.control.observation.pedestrians_world`); an absent row (radius 0) is nobody.
The robot's heading is its direction of travel (the simulator's holonomic robot has no other).
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from splc_domain.control.observation import FEATURES, PED_RADIUS_FEATURE, ROBOT_RADIUS_FEATURE, pedestrians_world
from splc_domain.dataset import OUTCOME_COLLISION, OUTCOME_SUCCESS


def _rounded(a: np.ndarray) -> list[Any]:
    return np.round(np.asarray(a, dtype=np.float64), 3).tolist()


def segment_scene(arrays: Mapping[str, np.ndarray], start: int, length: int, dt: float, discomfort_m: float) -> dict[str, Any]:
    """What the page needs to animate rows ``start .. start + length - 1`` of one episode."""
    rows = np.arange(start, start + length)
    obs = np.asarray(arrays["observations"][rows], dtype=np.float64)
    last_next = np.asarray(arrays["next_observations"][rows[-1]], dtype=np.float64)
    states = np.vstack([obs, last_next[None]])                                       # (L+1, 13 n)
    robot = np.vstack([arrays["robot_pos"][rows], arrays["next_robot_pos"][rows[-1]][None]]).astype(np.float64)
    goal = np.asarray(arrays["robot_goal"][rows[0]], dtype=np.float64)
    peds = pedestrians_world(states, robot, np.broadcast_to(goal, robot.shape))     # (L+1, n, 2)
    feats = states.reshape(len(states), -1, FEATURES)
    present = feats[..., PED_RADIUS_FEATURE] > 0
    step_vec = np.diff(robot, axis=0)
    heading = [math.atan2(goal[1] - robot[0, 1], goal[0] - robot[0, 0])]
    for dx, dy in step_vec:  # direction of travel; a standing robot keeps its last heading
        heading.append(math.atan2(dy, dx) if math.hypot(dx, dy) > 1e-6 else heading[-1])
    outcome = np.asarray(arrays["outcome"][rows])
    collided = np.flatnonzero(outcome == OUTCOME_COLLISION)
    reached = np.flatnonzero(outcome == OUTCOME_SUCCESS)
    step0 = int(arrays["step"][rows[0]])
    return {
        "episode": int(arrays["episode"][rows[0]]), "first_step": step0, "dt": dt,
        "times": _rounded((step0 + np.arange(length + 1)) * dt),
        "robot": _rounded(robot), "heading": _rounded(np.asarray(heading[1:] + heading[-1:])),
        "robot_radius": float(feats[0, 0, ROBOT_RADIUS_FEATURE]),
        "goal": _rounded(goal),
        "peds": [[_rounded(peds[t, i]) if present[t, i] else None for i in range(peds.shape[1])] for t in range(len(states))],
        "ped_radius": float(np.max(feats[..., PED_RADIUS_FEATURE], initial=0.0)),
        "discomfort_m": discomfort_m,
        "danger": np.asarray(arrays["danger"][rows], dtype=bool).tolist(),   # per transition: clearance below discomfort_m
        "collision_state": int(collided[0]) + 1 if collided.size else None,  # the state at which the robot touched someone
        "goal_state": int(reached[0]) + 1 if reached.size else None,
    }
