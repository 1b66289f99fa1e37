"""The project's messages as Foxglove's: one set of channels, fed live (``splc view``) or from a recording
(``splc export foxglove``).

Every channel carries a Foxglove schema (``foxglove.*``, protobuf-encoded by the Foxglove SDK), so any
Foxglove panel reads it without a project-specific decoder:

    /tf                    FrameTransforms  odom -> base_link (from odometry), base_link -> the scan's frame
    /robot/odometry        Odometry         pose in odom, base-frame velocity
    /robot/scene           SceneUpdate      footprint (disc of ``robot_radius``) and heading arrow, in base_link
    /goal                  PoseInFrame      the navigation goal
    /goal/scene            SceneUpdate      the goal as a disc of its tolerance
    /pedestrians/truth     SceneUpdate      one entity per pedestrian: disc, id, velocity arrow
    /pedestrians/tracked   SceneUpdate      the same for tracks, with the 2-sigma position covariance ellipse
    /scan                  LaserScan        ranges as measured (+inf: no return)
    /policy/action         Vector3          holonomic (vx, vy, 0) m/s or unicycle (v, 0, omega)
    /cmd_vel               Vector3          the command actually sent: (linear x, linear y, angular z)
    /health                Log              a service's health token appearing or going, and every second all of them
    /episodes              Log              episode starts and ends (seed, outcome)
    /worlds/scene          SceneUpdate      lockstep recordings: every world's robot, goal and pedestrians, each
                                            world in a frame world_<slot> that /tf lays out on a grid

Entities are replaced on every message (same ids) and given a lifetime, so a pedestrian that stops
being seen disappears instead of freezing.
"""
from __future__ import annotations

import math
from typing import Any

import foxglove
import numpy as np
from foxglove import channels as fc
from foxglove import messages as fm

from contracts import EpisodeEvent, LaserScan, NavGoal, Odometry, Pedestrians, PolicyAction, TransitionBatch, VelocityCommand
from splc_domain.control.observation import FEATURES, PED_RADIUS_FEATURE, pedestrians_world
from splc_domain.crowd import CrowdConfig

_CROWD = CrowdConfig()
"""The default world, whose robot and pedestrian radii the scene draws unless told otherwise."""

ODOM_FRAME, BASE_FRAME, MAP_FRAME = "odom", "base_link", "map"
WORLD_SPACING_M = 14.0
"""Lockstep worlds are laid out on a grid this far apart (a training world is about 10 m across)."""
LIFETIME_NS = 500_000_000
ROBOT_COLOUR = fm.Color(r=1.0, g=0.84, b=0.0, a=0.9)
GOAL_COLOUR = fm.Color(r=0.16, g=0.62, b=0.29, a=0.7)
TRUTH_COLOUR = fm.Color(r=0.12, g=0.47, b=0.71, a=0.8)
TRACK_COLOUR = fm.Color(r=0.84, g=0.15, b=0.16, a=0.8)
ELLIPSE_COLOUR = fm.Color(r=0.84, g=0.15, b=0.16, a=0.25)
TEXT_COLOUR = fm.Color(r=0.1, g=0.1, b=0.1, a=1.0)


def stamp(ns: int) -> fm.Timestamp:
    return fm.Timestamp(int(ns) // 1_000_000_000, int(ns) % 1_000_000_000)


def duration(ns: int) -> fm.Duration:
    return fm.Duration(int(ns) // 1_000_000_000, int(ns) % 1_000_000_000)


def yaw_quaternion(yaw: float) -> fm.Quaternion:
    return fm.Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def pose(x: float, y: float, yaw: float = 0.0, z: float = 0.0) -> fm.Pose:
    return fm.Pose(position=fm.Vector3(x=float(x), y=float(y), z=z), orientation=yaw_quaternion(yaw))


def disc(x: float, y: float, radius: float, colour: fm.Color, height: float = 0.05) -> fm.CylinderPrimitive:
    d = 2.0 * float(radius)
    return fm.CylinderPrimitive(pose=pose(x, y, z=height / 2), size=fm.Vector3(x=d, y=d, z=height), bottom_scale=1.0,
                                top_scale=1.0, color=colour)


def arrow(x: float, y: float, vx: float, vy: float, colour: fm.Color) -> fm.ArrowPrimitive | None:
    speed = math.hypot(vx, vy)
    if speed < 1e-3:
        return None
    return fm.ArrowPrimitive(pose=pose(x, y, math.atan2(vy, vx), z=0.1), shaft_length=0.7 * speed, shaft_diameter=0.03,
                             head_length=0.3 * speed + 0.05, head_diameter=0.08, color=colour)


def label(x: float, y: float, text: str) -> fm.TextPrimitive:
    return fm.TextPrimitive(pose=pose(x, y, z=0.4), billboard=True, font_size=14.0, scale_invariant=True,
                            color=TEXT_COLOUR, text=text)


def covariance_ellipse(x: float, y: float, cov: np.ndarray, sigmas: float = 2.0) -> fm.CylinderPrimitive | None:
    """The ``sigmas`` ellipse of a 2x2 position covariance as a flat cylinder (axes along its eigenvectors)."""
    c = np.asarray(cov, dtype=np.float64)[:2, :2]
    if not np.all(np.isfinite(c)) or np.allclose(c, 0.0):
        return None
    values, vectors = np.linalg.eigh(0.5 * (c + c.T))
    values = np.clip(values, 0.0, None)
    yaw = math.atan2(vectors[1, 1], vectors[0, 1])  # the larger axis (eigh sorts ascending)
    return fm.CylinderPrimitive(pose=pose(x, y, yaw, z=0.01),
                                size=fm.Vector3(x=2 * sigmas * math.sqrt(values[1]), y=2 * sigmas * math.sqrt(values[0]), z=0.02),
                                bottom_scale=1.0, top_scale=1.0, color=ELLIPSE_COLOUR)


def pedestrian_entities(ids: np.ndarray, position: np.ndarray, velocity: np.ndarray, radius: np.ndarray, frame: str,
                        ts: int, prefix: str, colour: fm.Color, covariance: np.ndarray | None = None) -> list[fm.SceneEntity]:
    out = []
    for i in range(len(ids)):
        x, y = float(position[i, 0]), float(position[i, 1])
        a = arrow(x, y, float(velocity[i, 0]), float(velocity[i, 1]), colour)
        cylinders = [disc(x, y, float(radius[i]) or _CROWD.ped_radius, colour, height=1.0)]  # no radius: the crowd's
        if covariance is not None:
            e = covariance_ellipse(x, y, covariance[i])
            if e is not None:
                cylinders.append(e)
        out.append(fm.SceneEntity(timestamp=stamp(ts), frame_id=frame, id=f"{prefix}{int(ids[i])}", lifetime=duration(LIFETIME_NS),
                                  cylinders=cylinders, arrows=[a] if a else [], texts=[label(x, y, str(int(ids[i])))]))
    return out


class FoxgloveScene:
    """The project's channels on one Foxglove context (a live server's or an MCAP writer's)."""

    def __init__(self, context: foxglove.Context, robot_radius: float = _CROWD.robot_radius) -> None:
        self.context, self.robot_radius = context, robot_radius
        self._channels: dict[str, Any] = {}
        self._world_slots: set[int] = set()

    def _channel(self, topic: str, kind: type) -> Any:
        """The channel of ``topic``, made on its first message: a viewer is offered only channels that carry data."""
        ch = self._channels.get(topic)
        if ch is None:
            ch = self._channels[topic] = kind(topic, context=self.context)
        return ch

    def topics(self) -> list[str]:
        """The topics that have had a message."""
        return sorted(self._channels)

    def _tf(self, transforms: list[fm.FrameTransform], t: int) -> None:
        self._channel("/tf", fc.FrameTransformsChannel).log(fm.FrameTransforms(transforms=transforms), log_time=t)

    # ------------------------------------------------------------------ one method per contract

    def log(self, msg: object, log_time_ns: int) -> bool:
        """Logs any contract this scene shows; False for one it does not."""
        handler = {Odometry: self.log_odometry, Pedestrians: self.log_pedestrians, LaserScan: self.log_scan,
                   NavGoal: self.log_goal, PolicyAction: self.log_action, VelocityCommand: self.log_command,
                   EpisodeEvent: self.log_episode, TransitionBatch: self.log_worlds}.get(type(msg))  # type: ignore[dict-item]
        if handler is None:
            return False
        handler(msg, log_time_ns)  # type: ignore[operator]
        return True

    def log_odometry(self, m: Odometry, t: int) -> None:
        ts = stamp(m.stamp_ns)
        frame = m.frame_id or ODOM_FRAME
        self._tf([fm.FrameTransform(timestamp=ts, parent_frame_id=frame, child_frame_id=BASE_FRAME,
                                   translation=fm.Vector3(x=m.x, y=m.y, z=0.0), rotation=yaw_quaternion(m.yaw))], t)
        self._channel("/robot/odometry", fc.OdometryChannel).log(fm.Odometry(timestamp=ts, frame_id=frame, body_frame_id=BASE_FRAME, pose=pose(m.x, m.y, m.yaw),
                                      linear_velocity=fm.Vector3(x=m.vx, y=m.vy, z=0.0),
                                      angular_velocity=fm.Vector3(x=0.0, y=0.0, z=m.wz)), log_time=t)
        heading = fm.ArrowPrimitive(pose=pose(0.0, 0.0, z=0.12), shaft_length=self.robot_radius, shaft_diameter=0.04,
                                    head_length=0.12, head_diameter=0.1, color=TEXT_COLOUR)
        self._channel("/robot/scene", fc.SceneUpdateChannel).log(fm.SceneUpdate(entities=[fm.SceneEntity(
            timestamp=ts, frame_id=BASE_FRAME, id="robot", frame_locked=True, lifetime=duration(LIFETIME_NS),
            cylinders=[disc(0.0, 0.0, self.robot_radius, ROBOT_COLOUR, height=0.2)], arrows=[heading])]), log_time=t)

    def log_pedestrians(self, m: Pedestrians, t: int) -> None:
        cov = m.covariance if m.source == "tracker" else None
        colour = TRACK_COLOUR if m.source == "tracker" else TRUTH_COLOUR
        entities = pedestrian_entities(m.ids, m.position, m.velocity, m.radius, m.frame_id or ODOM_FRAME, m.stamp_ns,
                                       f"{m.source}/", colour, cov)
        self._channel("/pedestrians/tracked" if m.source == "tracker" else "/pedestrians/truth", fc.SceneUpdateChannel).log(fm.SceneUpdate(deletions=[fm.SceneEntityDeletion(
            timestamp=stamp(m.stamp_ns), type=fm.SceneEntityDeletionType.All)], entities=entities), log_time=t)

    def log_scan(self, m: LaserScan, t: int) -> None:
        frame = m.frame_id or "laser"
        if frame != BASE_FRAME:  # the sensor's mount: at the base's centre (the contract carries no offset)
            self._tf([fm.FrameTransform(timestamp=stamp(m.stamp_ns), parent_frame_id=BASE_FRAME, child_frame_id=frame,
                                       translation=fm.Vector3(x=0.0, y=0.0, z=0.0), rotation=yaw_quaternion(0.0))], t)
        n = len(m.ranges)
        self._channel("/scan", fc.LaserScanChannel).log(fm.LaserScan(timestamp=stamp(m.stamp_ns), frame_id=frame, pose=pose(0.0, 0.0),
                                           start_angle=m.angle_min, end_angle=m.angle_min + m.angle_increment * max(n - 1, 0),
                                           ranges=[float(r) for r in m.ranges]), log_time=t)

    def log_goal(self, m: NavGoal, t: int) -> None:
        frame = m.frame_id or ODOM_FRAME
        self._channel("/goal", fc.PoseInFrameChannel).log(fm.PoseInFrame(timestamp=stamp(m.stamp_ns), frame_id=frame, pose=pose(m.x, m.y)), log_time=t)
        self._channel("/goal/scene", fc.SceneUpdateChannel).log(fm.SceneUpdate(entities=[fm.SceneEntity(
            timestamp=stamp(m.stamp_ns), frame_id=frame, id="goal", cylinders=[disc(m.x, m.y, max(m.tolerance, 0.1), GOAL_COLOUR)],
            texts=[label(m.x, m.y, f"goal {m.episode}")])]), log_time=t)

    def log_action(self, m: PolicyAction, t: int) -> None:
        a = np.asarray(m.action, dtype=np.float64)
        v = fm.Vector3(x=a[0], y=a[1], z=0.0) if m.kinematics == "holonomic" else fm.Vector3(x=a[0], y=0.0, z=a[1])
        self._channel("/policy/action", fc.Vector3Channel).log(v, log_time=t)

    def log_command(self, m: VelocityCommand, t: int) -> None:
        self._channel("/cmd_vel", fc.Vector3Channel).log(fm.Vector3(x=m.linear_x, y=m.linear_y, z=m.angular_z), log_time=t)

    def log_health(self, service: str, alive: bool, t: int) -> None:
        self._channel("/health", fc.LogChannel).log(fm.Log(timestamp=stamp(t), level=fm.LogLevel.Info if alive else fm.LogLevel.Warning, name=service,
                               message=f"{service} {'up' if alive else 'gone'}"), log_time=t)

    def log_health_summary(self, alive: dict[str, bool], t: int) -> None:
        """Every known service's state in one line (sent each second, so a viewer that joins late sees it too)."""
        up = sorted(k for k, v in alive.items() if v)
        gone = sorted(k for k, v in alive.items() if not v)
        text = f"up: {', '.join(up) or '-'}" + (f"; gone: {', '.join(gone)}" if gone else "")
        self._channel("/health", fc.LogChannel).log(fm.Log(
            timestamp=stamp(t), level=fm.LogLevel.Warning if gone else fm.LogLevel.Info, name="services", message=text), log_time=t)

    def log_episode(self, m: EpisodeEvent, t: int) -> None:
        text = (f"episode {m.episode} {m.event} (world {m.slot}, seed {m.seed})" if m.event == "start" else
                f"episode {m.episode} end: {m.outcome} after {m.steps} steps, {m.time_s:.2f} s (world {m.slot})")
        self._channel("/episodes", fc.LogChannel).log(fm.Log(timestamp=stamp(m.stamp_ns), level=fm.LogLevel.Info, name=f"world_{m.slot}", message=text), log_time=t)

    def log_worlds(self, m: TransitionBatch, t: int, episodes: set[int] | None = None) -> bool:
        """One tick of a lockstep recording: each world's robot, goal and pedestrians in its own frame world_<slot>
        (only the rows of ``episodes`` if given); False when no row was shown."""
        rows = np.arange(len(m.slots)) if episodes is None else np.flatnonzero(np.isin(m.episode, list(episodes)))
        if rows.size == 0:
            return False
        ts = stamp(m.stamp_ns)
        new = [int(s) for s in m.slots[rows] if int(s) not in self._world_slots]
        if new:
            self._world_slots.update(new)
            self._tf([self._world_frame(s, ts) for s in sorted(self._world_slots)], t)
        peds = pedestrians_world(m.obs[rows], m.robot_pos[rows], m.robot_goal[rows])
        feats = np.asarray(m.obs[rows]).reshape(len(rows), -1, FEATURES)
        entities = []
        for k, r in enumerate(rows):
            slot, frame = int(m.slots[r]), f"world_{int(m.slots[r])}"
            rx, ry = float(m.robot_pos[r, 0]), float(m.robot_pos[r, 1])
            gx, gy = float(m.robot_goal[r, 0]), float(m.robot_goal[r, 1])
            present = feats[k, :, PED_RADIUS_FEATURE] > 0
            robot = [disc(rx, ry, self.robot_radius, ROBOT_COLOUR, 0.2)]
            a = arrow(rx, ry, float(m.action[r, 0]), float(m.action[r, 1]), TEXT_COLOUR)
            entities.append(fm.SceneEntity(timestamp=ts, frame_id=frame, id=f"{frame}/robot", lifetime=duration(LIFETIME_NS),
                                           cylinders=robot + [disc(gx, gy, 0.15, GOAL_COLOUR)], arrows=[a] if a else [],
                                           texts=[label(rx, ry, f"episode {int(m.episode[r])} step {int(m.step[r])}")]))
            ids = np.flatnonzero(present)
            zero = np.zeros((len(ids), 2))
            entities += pedestrian_entities(ids, peds[k, ids], zero, feats[k, ids, PED_RADIUS_FEATURE], frame, m.stamp_ns,
                                            f"{frame}/ped", TRUTH_COLOUR)
        self._channel("/worlds/scene", fc.SceneUpdateChannel).log(fm.SceneUpdate(entities=entities), log_time=t)
        return True

    @staticmethod
    def _world_frame(slot: int, ts: fm.Timestamp) -> fm.FrameTransform:
        side = 8  # worlds per grid row
        return fm.FrameTransform(timestamp=ts, parent_frame_id=MAP_FRAME, child_frame_id=f"world_{slot}",
                                 translation=fm.Vector3(x=WORLD_SPACING_M * (slot % side), y=-WORLD_SPACING_M * (slot // side), z=0.0),
                                 rotation=yaw_quaternion(0.0))

