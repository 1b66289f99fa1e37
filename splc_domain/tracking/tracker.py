"""The leg tracker: scans in, confirmed person tracks in the odom frame out.

Per scan (:meth:`LegTracker.update`):

1. every track's Kalman filter predicts to the scan's stamp (:mod:`.kalman`);
2. points and clusters in the robot frame (:mod:`.segmentation`), leg,
   two-leg-blob and fragment candidates (:mod:`.features`,
   :mod:`.detection`), moved into odom with the scan's robot pose;
3. legs paired into person observations, a leg near a predicted track being
   kept from pairing with a leg near another track (:mod:`.pairing`);
4. GNN association with a Mahalanobis gate (:mod:`.association`);
5. matched tracks update; unmatched pair/blob observations start tentative
   tracks; tentative tracks are confirmed after ``confirm_hits`` hits within
   their first ``confirm_window`` scans, or dropped; tracks are deleted after
   ``max_coast_s`` without a hit or when their position std exceeds
   ``max_position_std``.

Only confirmed tracks are returned. Stamps must increase; a stamp that goes
back, or a gap over ``max_dt_s``, resets the tracker (a replayed bag or a
stalled driver would otherwise extrapolate tracks across the gap).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from filterpy.kalman import KalmanFilter

from . import kalman
from .association import associate, mahalanobis_sq
from .config import TrackerConfig
from .detection import detect_legs, observations
from .pairing import ObsKind, PersonObservation


@dataclass(frozen=True, slots=True)
class Track:
    """A confirmed person track in the odom frame."""

    id: int
    position: np.ndarray  # (2,) m
    velocity: np.ndarray  # (2,) m/s
    covariance: np.ndarray  # (4,4) over [x, y, vx, vy]
    last_seen_s: float  # stamp of the last observation


@dataclass(slots=True)
class _State:
    id: int
    kf: KalmanFilter
    last_hit_s: float
    hits: int = 1
    confirmed: bool = False
    history: list[bool] = field(default_factory=list)


class LegTracker:
    """Multi-person tracker over a stream of 2-D scans with odometry poses."""

    def __init__(self, config: TrackerConfig | None = None) -> None:
        self.config = config or TrackerConfig()
        self._tracks: list[_State] = []
        self._next_id = 1
        self._last_stamp: float | None = None
        self.last_observations: list[PersonObservation] = []  # odom frame, for inspection

    def reset(self) -> None:
        """Forget every track (ids keep counting, so they stay unique)."""
        self._tracks.clear()
        self._last_stamp = None

    def _obs_std(self, kind: ObsKind) -> float:
        c = self.config
        scale = {ObsKind.PAIR: 1.0, ObsKind.BLOB: c.blob_noise_scale, ObsKind.SINGLE: c.single_leg_noise_scale}
        return c.measurement_std * scale[kind]

    def update(
        self,
        scan_ranges: np.ndarray,
        angle_min: float,
        angle_increment: float,
        range_min: float,
        range_max: float,
        robot_pose: tuple[float, float, float] | np.ndarray,
        stamp_s: float,
    ) -> list[Track]:
        """Process one scan; returns the confirmed tracks, in odom.

        ``scan_ranges`` follow ``sensor_msgs/LaserScan`` (beam ``i`` at
        ``angle_min + i * angle_increment``; readings outside
        ``[range_min, range_max]`` or not finite are ignored) in the robot
        frame; ``robot_pose`` is (x, y, yaw) of that frame in odom at
        ``stamp_s`` (seconds, increasing). With the scanner off the robot
        origin, pass the laser frame's odom pose instead.
        """
        c = self.config
        if not math.isfinite(stamp_s):
            raise ValueError(f"stamp_s must be finite, got {stamp_s!r}")
        if self._last_stamp is not None and not 0.0 <= stamp_s - self._last_stamp <= c.max_dt_s:
            self.reset()
        dt = 0.0 if self._last_stamp is None else stamp_s - self._last_stamp
        self._last_stamp = stamp_s

        for t in self._tracks:
            kalman.predict(t.kf, dt, c.accel_std)
        pred_xy = np.array([t.kf.x[:2] for t in self._tracks]).reshape(-1, 2)
        # Pair legs in odom, where the predicted tracks are, so that a leg
        # claimed by one track is not paired with a leg claimed by another.
        found = detect_legs(c, scan_ranges, angle_min, angle_increment, range_min, range_max).to_odom(robot_pose)
        seen = observations(c, found, pred_xy)
        self.last_observations = seen
        obs_xy = np.array([o.position for o in seen]).reshape(-1, 2)
        obs_var = np.array([self._obs_std(o.kind) ** 2 for o in seen])

        d2, log_det = mahalanobis_sq(pred_xy, kalman.position_covariances([t.kf for t in self._tracks]), obs_xy, obs_var)
        near = np.hypot(*(obs_xy[None, :, :] - pred_xy[:, None, :]).transpose(2, 0, 1)) <= c.max_association_distance
        matches, _, free_obs = associate(d2, log_det, c.gate_chi2, near)

        hit = np.zeros(len(self._tracks), dtype=bool)
        for ti, oi in matches:
            t = self._tracks[ti]
            kalman.update(t.kf, obs_xy[oi], math.sqrt(obs_var[oi]))
            t.hits += 1
            t.last_hit_s = stamp_s
            hit[ti] = True
        for t, h in zip(self._tracks, hit.tolist()):
            if not t.confirmed:
                t.history.append(h)
        self._tracks = [t for t in self._tracks if self._keep(t, stamp_s)]

        live_xy = np.array([t.kf.x[:2] for t in self._tracks]).reshape(-1, 2)
        for oi in free_obs:
            if seen[oi].kind is ObsKind.SINGLE and not c.single_leg_starts_track:
                continue
            if len(live_xy) and np.hypot(*(live_xy - obs_xy[oi]).T).min() < c.min_new_track_distance:
                continue
            live_xy = np.vstack([live_xy, obs_xy[oi]])  # nor may two new tracks start on one person
            kf = kalman.new_filter(obs_xy[oi], math.sqrt(obs_var[oi]), c.initial_velocity_std)
            self._tracks.append(_State(self._next_id, kf, stamp_s, history=[True]))
            self._next_id += 1
        for t in self._tracks:
            if not t.confirmed and sum(t.history) >= c.confirm_hits:
                t.confirmed = True
        return [
            Track(t.id, t.kf.x[:2].copy(), t.kf.x[2:].copy(), t.kf.P.copy(), t.last_hit_s)
            for t in self._tracks
            if t.confirmed
        ]

    def _keep(self, t: _State, stamp_s: float) -> bool:
        """Track management: is ``t`` still alive after this scan?"""
        c = self.config
        if not t.confirmed and sum(t.history) + max(c.confirm_window - len(t.history), 0) < c.confirm_hits:
            return False  # can no longer reach M hits within its first N scans
        if stamp_s - t.last_hit_s > c.max_coast_s:
            return False
        return kalman.position_std_max(t.kf) <= c.max_position_std

    @property
    def all_tracks(self) -> list[tuple[int, bool]]:
        """(id, confirmed) of every live track, tentative ones included (for inspection)."""
        return [(t.id, t.confirmed) for t in self._tracks]
