"""Lockstep simulation streams: many worlds stepped together, one message per tick.

The simulator publishes ``WorldsState`` (everything a commanding service needs to
act), waits for the ``ActionBatch`` of the same tick, steps, then publishes the
``TransitionBatch`` (the dataset stream) and ``EpisodeEvent``s. Arrays are
indexed by world slot; B = number of active slots in this tick, N = pedestrians,
K = LiDAR beams.
"""
from __future__ import annotations

from typing import Annotated

import numpy as np

from contracts._base import Contract, contract
from contracts._fields import Arr, F, Qos


@contract("splc.WorldsState", version=2, stream="worlds/state", qos=Qos.LOSSLESS)
class WorldsState(Contract):
    """State of every active world before the tick's step (v2: optional LiDAR scans, perception in the loop)."""

    tick: Annotated[int, F(ge=0, doc="lockstep counter; the answer must carry the same tick")]
    stamp_ns: Annotated[int, F(unit="ns", ge=0)]
    config_id: Annotated[str, F(doc="hash of the world config, so commanders can check they match")]
    slots: Annotated[np.ndarray, Arr("int32", (None,), ge=0, doc="world slot of each row")]
    episode: Annotated[np.ndarray, Arr("int64", (None,), ge=0, doc="episode id (dataset order)")]
    seed: Annotated[np.ndarray, Arr("int64", (None,), ge=0, doc="episode seed")]
    step: Annotated[np.ndarray, Arr("int32", (None,), ge=0, doc="step index within the episode")]
    reset_draws: Annotated[np.ndarray, Arr("int64", (None,), ge=0, doc="random draws the scenario used, so a behaviour policy can continue the episode's stream")]
    time_s: Annotated[np.ndarray, Arr("float64", (None,), unit="s", ge=0)]
    robot_pos: Annotated[np.ndarray, Arr("float64", (None, 2), unit="m")]
    robot_vel: Annotated[np.ndarray, Arr("float64", (None, 2), unit="m/s", doc="world-frame velocity (the previous action)")]
    robot_theta: Annotated[np.ndarray, Arr("float64", (None,), unit="rad")]
    robot_goal: Annotated[np.ndarray, Arr("float64", (None, 2), unit="m")]
    ped_pos: Annotated[np.ndarray, Arr("float64", (None, None, 2), unit="m")]
    ped_vel: Annotated[np.ndarray, Arr("float64", (None, None, 2), unit="m/s")]
    ped_goal: Annotated[np.ndarray, Arr("float64", (None, None, 2), unit="m")]
    obs: Annotated[np.ndarray, Arr("float32", (None, None), doc="robot-centric observation, 13 features per pedestrian")]
    scans: Annotated[np.ndarray | None, Arr(
        "float32", (None, None), unit="m", finite=False, ge=0,
        doc="(B, K) LiDAR scan of each row's robot, rendered when the RunRequest asked for lidar (null otherwise): "
            "beam i at scan_angle_min + i * scan_angle_increment in the robot frame (odom = world), +inf = no return")] = None
    scan_angle_min: Annotated[float, F(unit="rad", doc="as LaserScan.angle_min")] = 0.0
    scan_angle_increment: Annotated[float, F(unit="rad", ge=0, doc="as LaserScan.angle_increment")] = 0.0
    scan_range_min: Annotated[float, F(unit="m", ge=0, doc="as LaserScan.range_min")] = 0.0
    scan_range_max: Annotated[float, F(unit="m", ge=0, doc="as LaserScan.range_max")] = 0.0


@contract("splc.ActionBatch", version=1, stream="worlds/action", qos=Qos.LOSSLESS)
class ActionBatch(Contract):
    """One action per active world: (vx, vy) m/s holonomic or (v m/s, omega rad/s) unicycle."""

    tick: Annotated[int, F(ge=0)]
    stamp_ns: Annotated[int, F(unit="ns", ge=0)]
    slots: Annotated[np.ndarray, Arr("int32", (None,), ge=0)]
    actions: Annotated[np.ndarray, Arr("float64", (None, 2))]
    source: Annotated[str, F(doc="policy name, e.g. behaviour-orca or a policy hash")]


@contract("splc.TransitionBatch", version=1, stream="worlds/transitions", qos=Qos.LOSSLESS)
class TransitionBatch(Contract):
    """The transitions of one tick: the rows of the offline dataset."""

    tick: Annotated[int, F(ge=0)]
    stamp_ns: Annotated[int, F(unit="ns", ge=0)]
    slots: Annotated[np.ndarray, Arr("int32", (None,), ge=0)]
    episode: Annotated[np.ndarray, Arr("int64", (None,), ge=0)]
    step: Annotated[np.ndarray, Arr("int32", (None,), ge=0)]
    obs: Annotated[np.ndarray, Arr("float32", (None, None))]
    action: Annotated[np.ndarray, Arr("float32", (None, 2))]
    reward: Annotated[np.ndarray, Arr("float32", (None,), doc="environment reward")]
    next_obs: Annotated[np.ndarray, Arr("float32", (None, None))]
    outcome: Annotated[np.ndarray, Arr("int8", (None,), ge=0, le=3, doc="0 running, 1 success, 2 collision, 3 timeout")]
    danger: Annotated[np.ndarray, Arr("bool", (None,), doc="clearance below the discomfort distance during the step")]
    dmin: Annotated[np.ndarray, Arr("float32", (None,), unit="m", doc="smallest clearance along the step")]
    goal_dist: Annotated[np.ndarray, Arr("float32", (None,), unit="m", ge=0, doc="robot to goal after the step")]
    robot_pos: Annotated[np.ndarray, Arr("float32", (None, 2), unit="m", doc="before the step")]
    next_robot_pos: Annotated[np.ndarray, Arr("float32", (None, 2), unit="m")]
    robot_goal: Annotated[np.ndarray, Arr("float32", (None, 2), unit="m")]


@contract("splc.EpisodeEvent", version=1, stream="episodes", qos=Qos.LOSSLESS)
class EpisodeEvent(Contract):
    """Start or end of one episode, with its seed, outcome and metrics."""

    stamp_ns: Annotated[int, F(unit="ns", ge=0)]
    event: Annotated[str, F(choices=("start", "end"))]
    slot: Annotated[int, F(ge=0)]
    episode: Annotated[int, F(ge=0)]
    seed: Annotated[int, F(ge=0)]
    outcome: Annotated[str, F(choices=("running", "success", "collision", "timeout", "aborted"))]
    steps: Annotated[int, F(ge=0)]
    time_s: Annotated[float, F(unit="s", ge=0)]
    metrics: Annotated[dict[str, float], F(doc="return, path_length_m, min_separation_m, danger_steps, ...")]


@contract("splc.RunFinished", version=2, stream="run", qos=Qos.LOSSLESS)
class RunFinished(Contract):
    """The simulator reached its episode or transition budget (v2: names the run)."""

    stamp_ns: Annotated[int, F(unit="ns", ge=0)]
    run_id: Annotated[str, F(doc="the RunRequest answered, or the config run")]
    episodes: Annotated[int, F(ge=0)]
    transitions: Annotated[int, F(ge=0)]
    reason: Annotated[str, F()]


@contract("splc.RunRequest", version=2, stream="run/request", qos=Qos.LOSSLESS)
class RunRequest(Contract):
    """Ask a simulator serving requests to run a set of episodes (evaluation, periodic checks; v2: lidar)."""

    stamp_ns: Annotated[int, F(unit="ns", ge=0)]
    run_id: Annotated[str, F()]
    seed_plan: Annotated[str, F(choices=("train", "test", "val", "custom"))]
    seed_start: Annotated[int, F(ge=0, doc="first seed of a custom plan")]
    episodes: Annotated[int, F(ge=1)]
    worlds: Annotated[int, F(ge=1, le=4096)]
    lidar: Annotated[bool, F(doc="render a LiDAR scan of every world each tick into WorldsState.scans (perception in the loop)")] = False


@contract("splc.EvaluationFinished", version=1, stream="eval/finished", qos=Qos.LOSSLESS)
class EvaluationFinished(Contract):
    """An evaluation run is complete; its metrics (rates, times in s, lengths in m)."""

    stamp_ns: Annotated[int, F(unit="ns", ge=0)]
    run_id: Annotated[str, F()]
    method: Annotated[str, F()]
    metrics: Annotated[dict[str, float], F()]
