"""Perception in the loop: the policy's observation from tracked pedestrians instead of ground truth.

With ``perception = "tracker"`` the evaluator asks the simulator for LiDAR scans
(``RunRequest.lidar``) and answers each WorldsState with observations built the
way the robot builds them: one :class:`~splc_domain.tracking.LegTracker` per world
slot (reset when an episode starts in that slot) takes the slot's scan with the
robot's pose (odom = world frame in the simulator) and the world's time as its
stamp, and its confirmed tracks (position, velocity, the world's nominal
pedestrian radius) go through :func:`splc_domain.control.observation_for_policy`,
the function the policy service uses on the TurtleBot, with the same rule for a
count other than the policy's: the nearest ``num_peds`` tracks are kept, missing
pedestrians become absent rows (radius 0, ``pad_distance`` behind the robot), which the
policies' set encoders leave out. The
robot's own state (position, velocity, heading, goal) is odometry, exact here as
in the realtime simulator. Collisions and success stay the simulator's, judged
on the true state.

Two controls take the tracker out and keep everything else (issue 19's control): ``true-tracks``
hands the same observation builder every true pedestrian as a perfect track, so any loss against
``truth`` is a bug in that path; ``visible-tracks`` hands it only the true pedestrians the scan sees
(:func:`visible_pedestrians`), so the loss against ``true-tracks`` is what occlusion and range cost,
and the rest, down to ``tracker``, is tracking.

Tracking quality is scored per scan against the true pedestrians with the
scorer of ``splc bench tracker`` (:mod:`services.bench.tracker_bench`: CLEAR MOT
within 3 m of the robot, matches up to 0.5 m), so the figures compare with it.
Pedestrians the LiDAR cannot see (occluded, too far) count as misses: that is
what the policy faces on the robot.
"""
from __future__ import annotations

import time

import numpy as np

from contracts import WorldsState
from splc_domain.control import observation_for_policy
from splc_domain.control.observation import PAD_DISTANCE_M
from splc_domain.crowd import CrowdConfig
from splc_domain.tracking import LegTracker, Track, TrackerConfig
from splc_domain.tracking.mot_metrics import MotTally, score_scan


def observation_from_pedestrians(world: CrowdConfig, s: WorldsState, row: int, peds_xy: np.ndarray, peds_vel: np.ndarray,
                                 num_peds: int, pad_distance: float = PAD_DISTANCE_M) -> np.ndarray:
    """Row ``row``'s observation with these pedestrians, as the policy service builds it (odom = world)."""
    return observation_for_policy(s.robot_pos[row], s.robot_vel[row], float(s.robot_theta[row]), s.robot_goal[row], peds_xy, peds_vel,
                                  world.kinematics, num_peds=num_peds, radius=world.robot_radius, v_pref=world.robot_v_pref,
                                  ped_radius=world.ped_radius, pad_distance=pad_distance)


RECALL_BINS_M = tuple(0.5 * (k + 1) for k in range(16))
"""Upper edges of the robot-distance bins of ``tracking_recall_by_distance`` (0.5 m wide, to 8 m)."""
MATCH_M = 0.5
"""A true pedestrian counts as seen when a track lies within this of it (the MOT scorer's gate)."""
TRACK_SOURCES = ("tracker", "true-tracks", "visible-tracks")
"""Where the tracks come from: the leg tracker on the scan, every true pedestrian, or the true ones the scan sees."""
VISIBLE_WITHIN_M = 0.2
"""A pedestrian is seen when a beam ends within its radius plus this of its centre (its legs swing out to
about a stride's half-amplitude beside the body circle)."""


def visible_pedestrians(scan: np.ndarray, angle_min: float, angle_increment: float, range_max: float,
                        robot_xy: np.ndarray, robot_theta: float, peds_xy: np.ndarray, ped_radius: float,
                        min_beams: int = 1) -> np.ndarray:
    """(N,) bool: which pedestrians at least ``min_beams`` beams of ``scan`` (robot frame, ranges in m) end on."""
    ranges = np.asarray(scan, dtype=np.float64)
    hit = np.isfinite(ranges) & (ranges < range_max)
    if not hit.any() or len(peds_xy) == 0:
        return np.zeros(len(peds_xy), dtype=bool)
    angles = robot_theta + angle_min + angle_increment * np.flatnonzero(hit)
    ends = np.asarray(robot_xy, dtype=np.float64) + ranges[hit, None] * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    dist = np.linalg.norm(ends[None, :, :] - np.asarray(peds_xy, dtype=np.float64)[:, None, :], axis=2)
    return (dist <= ped_radius + VISIBLE_WITHIN_M).sum(axis=1) >= min_beams


class TrackedPerception:
    """Observations from tracks, one leg tracker per world slot (or a control's true tracks); tracking figures."""

    def __init__(self, world: CrowdConfig, num_peds: int, tracker: TrackerConfig | None = None, pad_distance: float = PAD_DISTANCE_M,
                 source: str = "tracker") -> None:
        if source not in TRACK_SOURCES:
            raise ValueError(f"source must be one of {TRACK_SOURCES}, got {source!r}")
        self.world, self.num_peds, self.pad_distance, self.source = world, num_peds, pad_distance, source
        self.tracker_config = tracker or TrackerConfig()
        self.trackers: dict[int, LegTracker] = {}
        self.episode_of: dict[int, int] = {}
        self.last_id: dict[int, dict[int, int]] = {}
        self.tally = MotTally()
        self.tracks_seen = 0
        self.padded = 0
        self.differs = 0
        self.feature_abs_err = 0.0
        self.scan_ms: list[float] = []
        self.seen_by_distance = np.zeros(len(RECALL_BINS_M))
        self.truth_by_distance = np.zeros(len(RECALL_BINS_M))

    def _tracker(self, slot: int, episode: int, step: int) -> LegTracker:
        """The slot's tracker, reset when a new episode starts there."""
        tr = self.trackers.get(slot)
        if tr is None:
            tr = self.trackers[slot] = LegTracker(self.tracker_config)
        if step == 0 or self.episode_of.get(slot) != episode:
            tr.reset()
            self.episode_of[slot] = episode
            self.last_id[slot] = {}
        return tr

    def observe(self, s: WorldsState) -> np.ndarray:
        """(B, 13 * num_peds) float32 observations of the state's rows, from their scans."""
        if s.scans is None:
            raise ValueError("WorldsState without scans: the simulator did not render LiDAR (RunRequest.lidar)")
        n = len(s.slots)
        obs = np.empty((n, 13 * self.num_peds), dtype=np.float32)
        for i in range(n):
            slot = int(s.slots[i])
            tr = self._tracker(slot, int(s.episode[i]), int(s.step[i]))
            pose = (float(s.robot_pos[i, 0]), float(s.robot_pos[i, 1]), float(s.robot_theta[i]))
            t0 = time.perf_counter()
            if self.source == "tracker":
                tracks = tr.update(s.scans[i], s.scan_angle_min, s.scan_angle_increment, s.scan_range_min,
                                   s.scan_range_max, robot_pose=pose, stamp_s=float(s.time_s[i]))
            else:
                tracks = self._true_tracks(s, i)
            self.scan_ms.append((time.perf_counter() - t0) * 1e3)
            xy = np.array([t.position for t in tracks], dtype=np.float64).reshape(-1, 2)
            vel = np.array([t.velocity for t in tracks], dtype=np.float64).reshape(-1, 2)
            obs[i] = observation_from_pedestrians(self.world, s, i, xy, vel, self.num_peds, self.pad_distance)
            self._score(s, i, slot, tracks, obs[i])
        return obs

    def _true_tracks(self, s: WorldsState, i: int) -> list[Track]:
        """The true pedestrians of row ``i`` as perfect tracks (id = index): all, or those the scan sees."""
        xy, vel = np.asarray(s.ped_pos[i], dtype=np.float64), np.asarray(s.ped_vel[i], dtype=np.float64)
        keep = np.ones(len(xy), dtype=bool)
        if self.source == "visible-tracks":
            keep = visible_pedestrians(s.scans[i], s.scan_angle_min, s.scan_angle_increment, s.scan_range_max,
                                       s.robot_pos[i], float(s.robot_theta[i]), xy, self.world.ped_radius)
        stamp = float(s.time_s[i])
        return [Track(id=int(j), position=xy[j].copy(), velocity=vel[j].copy(), covariance=np.zeros((4, 4)),
                      last_seen_s=stamp) for j in np.flatnonzero(keep)]

    def _score(self, s: WorldsState, i: int, slot: int, tracks: list[Track], obs: np.ndarray) -> None:
        score_scan(self.tally, tracks, np.asarray(s.ped_pos[i]), np.asarray(s.ped_vel[i]), np.asarray(s.robot_pos[i]), self.last_id[slot])
        self.tally.sim_s += self.world.dt
        self._score_distance(np.asarray(s.ped_pos[i], dtype=np.float64), np.asarray(s.robot_pos[i], dtype=np.float64), tracks)
        self.tracks_seen += len(tracks)
        self.padded += max(self.num_peds - len(tracks), 0)
        if obs.shape == s.obs[i].shape:  # the ground-truth observation the policy would have seen
            err = np.abs(obs - s.obs[i])
            self.feature_abs_err += float(err.mean())
            self.differs += bool(err.max() > 1e-6)

    def _score_distance(self, peds: np.ndarray, robot: np.ndarray, tracks: list[Track]) -> None:
        if len(peds) == 0:
            return
        d = np.linalg.norm(peds - robot, axis=1)
        b = np.minimum(np.searchsorted(RECALL_BINS_M, d), len(RECALL_BINS_M) - 1)
        seen = np.zeros(len(peds), dtype=bool)
        if tracks:
            t = np.array([tr.position for tr in tracks], dtype=np.float64).reshape(-1, 2)
            seen = (np.linalg.norm(peds[:, None, :] - t[None, :, :], axis=2) <= MATCH_M).any(axis=1)
        np.add.at(self.truth_by_distance, b, 1.0)
        np.add.at(self.seen_by_distance, b, seen.astype(float))

    def recall_by_distance(self) -> dict[str, float | None]:
        """Share of the true pedestrians with a track within MATCH_M, per robot-distance bin (upper edge, m)."""
        return {f"{edge:.1f}": (float(self.seen_by_distance[k] / self.truth_by_distance[k])
                                if self.truth_by_distance[k] else None) for k, edge in enumerate(RECALL_BINS_M)}

    def metrics(self) -> dict[str, float]:
        """Tracking figures over every scan of the run (``tracking_*``), NaN where undefined."""
        t = self.tally
        frames = max(t.frames, 1)
        nan = float("nan")
        ms = np.asarray(self.scan_ms or [nan])
        return {
            "tracking_scans": float(t.frames),
            "tracking_tracks_per_step": self.tracks_seen / frames,
            "tracking_truth_within_3m_per_step": t.gt / frames,
            "tracking_recall_3m": 1.0 - t.fn / t.gt if t.gt else nan,
            "tracking_false_positives_per_step": t.fp / frames,
            "tracking_mota": t.mota,
            "tracking_id_switches_per_min": t.idsw / (t.sim_s / 60.0) if t.sim_s else nan,
            "tracking_position_rmse_m": float(np.sqrt(np.mean(t.pos_sq))) if t.pos_sq else nan,
            "tracking_velocity_rmse_mps": float(np.sqrt(np.mean(t.vel_sq))) if t.vel_sq else nan,
            "tracking_padded_peds_per_step": self.padded / frames,
            "tracking_obs_differs": self.differs / frames,
            "tracking_obs_mae": self.feature_abs_err / frames,
            "tracker_scan_ms_p50": float(np.percentile(ms, 50)),
            "tracker_scan_ms_p99": float(np.percentile(ms, 99)),
            "tracking_recall_by_distance": self.recall_by_distance(),  # type: ignore[dict-item]
        }
