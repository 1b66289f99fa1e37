"""One canonical example per contract: the source of the golden wire fixtures."""
from __future__ import annotations

from typing import Callable

import numpy as np

import contracts as c
from contracts import Contract

EXAMPLES: dict[str, Callable[[], Contract]] = {
    "splc.ServiceStatus": lambda: c.ServiceStatus(
        service="recorder", kind="recorder", state="ready", pid=42, uptime_s=1.5, received=10, published=3,
        dropped=1, lost=0, detail={"written": 10.0}, message="ok"),
    "splc.ArtifactAnnounced": lambda: c.ArtifactAnnounced(
        kind="dataset", name="d.npz", sha256="ab" * 32, size_bytes=123, producer="builder", meta={"a": "b"}),
    "splc.ArtifactChunk": lambda: c.ArtifactChunk(sha256="ab" * 32, index=0, count=1, size_bytes=3, data=b"xyz"),
    "splc.Blob": lambda: c.Blob(index=7, stamp_ns=1_700_000_000_000_000_000, data=b"\x00\x01"),
}


def _a(shape: tuple[int, ...], dtype: str, start: float = 0.0) -> np.ndarray:
    """Deterministic example arrays: start, start+0.5, ... in the given shape."""
    n = int(np.prod(shape))
    return (start + 0.5 * np.arange(n)).reshape(shape).astype(dtype)


EXAMPLES.update({
    "splc.Odometry": lambda: c.Odometry(stamp_ns=10, frame_id="odom", x=1.0, y=-2.0, yaw=0.5, vx=0.3, vy=0.0, wz=-0.1),
    "splc.Pedestrians": lambda: c.Pedestrians(
        stamp_ns=11, frame_id="odom", source="tracker", ids=np.array([3, 7], dtype=np.int32),
        position=_a((2, 2), "float64"), velocity=_a((2, 2), "float64", 1.0), covariance=_a((2, 4, 4), "float32"),
        radius=np.array([0.3, 0.3], dtype=np.float32)),
    "splc.LaserScan": lambda: c.LaserScan(
        stamp_ns=12, frame_id="laser", angle_min=-np.pi, angle_increment=np.pi / 2, range_min=0.15, range_max=12.0,
        scan_time=0.18, ranges=np.array([1.0, np.inf, 2.5, 0.2], dtype=np.float32)),
    "splc.VelocityCommand": lambda: c.VelocityCommand(stamp_ns=13, linear_x=0.2, linear_y=0.0, angular_z=0.4, source="policy"),
    "splc.StopCommand": lambda: c.StopCommand(stamp_ns=14, stop=True, reason="operator"),
    "splc.WorldsState": lambda: c.WorldsState(
        tick=3, stamp_ns=15, config_id="abc", slots=np.array([0, 1], dtype=np.int32), episode=np.array([4, 5]),
        seed=np.array([2004, 2005]), step=np.array([2, 0], dtype=np.int32), reset_draws=np.array([14, 16]),
        time_s=np.array([0.5, 0.0]), robot_pos=_a((2, 2), "float64"), robot_vel=_a((2, 2), "float64"),
        robot_theta=np.array([1.5, 1.5]), robot_goal=_a((2, 2), "float64", 4.0), ped_pos=_a((2, 3, 2), "float64"),
        ped_vel=_a((2, 3, 2), "float64"), ped_goal=_a((2, 3, 2), "float64", -1.0), obs=_a((2, 39), "float32"),
        scans=np.array([[1.0, np.inf, 2.5, 0.2], [np.inf, 3.0, 0.5, 11.5]], dtype=np.float32), scan_angle_min=-np.pi,
        scan_angle_increment=np.pi / 2, scan_range_min=0.15, scan_range_max=12.0),
    "splc.ActionBatch": lambda: c.ActionBatch(
        tick=3, stamp_ns=16, slots=np.array([0, 1], dtype=np.int32), actions=_a((2, 2), "float64", -0.5), source="orca"),
    "splc.TransitionBatch": lambda: c.TransitionBatch(
        tick=3, stamp_ns=17, slots=np.array([0], dtype=np.int32), episode=np.array([4]), step=np.array([2], dtype=np.int32),
        obs=_a((1, 39), "float32"), action=_a((1, 2), "float32"), reward=np.array([-0.01], dtype=np.float32),
        next_obs=_a((1, 39), "float32", 1.0), outcome=np.array([0], dtype=np.int8), danger=np.array([True]),
        dmin=np.array([0.1], dtype=np.float32), goal_dist=np.array([6.5], dtype=np.float32),
        robot_pos=_a((1, 2), "float32"), next_robot_pos=_a((1, 2), "float32", 0.25), robot_goal=_a((1, 2), "float32", 4.0)),
    "splc.EpisodeEvent": lambda: c.EpisodeEvent(
        stamp_ns=18, event="end", slot=1, episode=5, seed=2005, outcome="success", steps=44, time_s=11.0,
        metrics={"return": 0.9, "path_length_m": 8.4}),
    "splc.RunFinished": lambda: c.RunFinished(stamp_ns=19, run_id="config", episodes=10, transitions=500, reason="transition budget"),
    "splc.RunRequest": lambda: c.RunRequest(stamp_ns=21, run_id="eval-3", seed_plan="test", seed_start=0, episodes=500, worlds=100,
                                                   lidar=True),
})
EXAMPLES["splc.NavGoal"] = lambda: c.NavGoal(stamp_ns=20, frame_id="odom", x=0.0, y=4.0, tolerance=0.3, episode=2)
EXAMPLES["splc.PreferenceQuery"] = lambda: c.PreferenceQuery(
    index=0, label_set="splc-abc", method="splc", dataset="d0", start0=10, start1=120, episode0=0, episode1=1,
    obs0=_a((3, 4), "float32"), act0=_a((3, 2), "float32"), obs1=_a((3, 4), "float32", 2.0), act1=_a((3, 2), "float32", 1.0),
    y0=0.7, y1=0.3, branch="progress", alpha=0.0, features={"progress0": 1.5, "progress1": 0.5})
EXAMPLES["splc.LabelSetFinished"] = lambda: c.LabelSetFinished(
    label_set="splc-abc", method="splc", dataset="d0", queries=2000, stats={"branch/collision": 634.0})
EXAMPLES["splc.EvaluationFinished"] = lambda: c.EvaluationFinished(stamp_ns=22, run_id="eval-1", method="SPLC-IQL", metrics={"success": 0.946})
EXAMPLES["splc.PolicyAction"] = lambda: c.PolicyAction(
    stamp_ns=23, kinematics="holonomic", action=np.array([0.25, -1.0]), action_high=np.array([1.0, 1.0]),
    perception_stamp_ns=22, policy="goal")
EXAMPLES["splc.JobFinished"] = lambda: c.JobFinished(job="reward", kind="reward_model", ok=True, outputs={"model": "m.pt"},
                                                  metrics={"heldout_accuracy": 0.95}, message="done")
