"""Tracks pedestrians from each LaserScan with the newest Odometry, publishes them in the odom frame.

A scan is processed with the odometry closest before it (a scan older than
``max_odom_age_s`` relative to the newest odometry is still used, but counted),
so the robot's own motion is removed before the Kalman filters see the legs.
"""
from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from adapters.bus import Received
from contracts import LaserScan, Odometry, Pedestrians, keys
from services.runtime import Service, ServiceConfig, opt
from splc_domain.tracking import LegTracker, TrackerConfig


@dataclasses.dataclass(frozen=True)
class LegTrackerConfig(ServiceConfig):
    process_accel_std: float = opt(0.6, gt=0)
    """Kalman process noise: acceleration std, m/s^2."""
    measurement_std: float = opt(0.06, gt=0)
    """Kalman measurement noise of a leg-pair observation, m."""
    max_odom_age_s: float = opt(0.5, gt=0)
    """Odometry older than this relative to the scan is counted as stale."""
    output_stream: str = "peds/tracked"
    """Stream the tracks are published on (splc/<robot>/<stream>)."""


def make_tracker(cfg: LegTrackerConfig) -> LegTracker:
    return LegTracker(dataclasses.replace(TrackerConfig(), accel_std=cfg.process_accel_std, measurement_std=cfg.measurement_std))


def track_scan(tracker: LegTracker, scan: LaserScan, odom: Odometry) -> Pedestrians:
    """One scan through the tracker with the odometry the service holds when it arrives; the tracks as published."""
    tracks = tracker.update(scan.ranges, scan.angle_min, scan.angle_increment, scan.range_min, scan.range_max,
                            robot_pose=(odom.x, odom.y, odom.yaw), stamp_s=scan.stamp_ns / 1e9)
    n = len(tracks)
    return Pedestrians(
        stamp_ns=scan.stamp_ns, frame_id=odom.frame_id, source="tracker",
        ids=np.array([t.id for t in tracks], dtype=np.int32),
        position=np.array([t.position for t in tracks], dtype=np.float64).reshape(n, 2),
        velocity=np.array([t.velocity for t in tracks], dtype=np.float64).reshape(n, 2),
        covariance=np.array([t.covariance for t in tracks], dtype=np.float32).reshape(n, 4, 4),
        radius=np.full(n, 0.3, dtype=np.float32))


def track_recording(paths: Iterable[str | Path], robot: str = "sim0", cfg: LegTrackerConfig | None = None) -> list[Pedestrians]:
    """The tracks the service would publish for a recording's scans, each with the newest odometry logged before it
    (as on the bus, where the service holds the last odometry it received)."""
    from adapters.recording import iter_contracts

    tracker = make_tracker(cfg or LegTrackerConfig(robot=robot))
    odom: Odometry | None = None
    out = []
    wanted = (keys.stream(robot, Odometry.STREAM), keys.stream(robot, LaserScan.STREAM))
    for _rec, msg in iter_contracts(paths, keys=wanted):
        if isinstance(msg, Odometry):
            odom = msg
        elif isinstance(msg, LaserScan) and odom is not None:
            out.append(track_scan(tracker, msg, odom))
    return out


class LegTrackerService(Service[LegTrackerConfig]):
    """LiDAR leg detection and Kalman tracking of pedestrians."""

    kind = "leg_tracker"
    Config = LegTrackerConfig

    def setup(self) -> None:
        cfg = self.config
        self.tracker = make_tracker(cfg)
        self._odom: Odometry | None = None
        self._lock = threading.Lock()
        self.scans = self.stale = 0
        self.latency_ms: list[float] = []
        self.pub = self.bus.publisher(Pedestrians, keys.stream(cfg.robot, cfg.output_stream))
        self.bus.subscribe(Odometry, keys.stream(cfg.robot, Odometry.STREAM), self._on_odom)
        self.bus.subscribe(LaserScan, keys.stream(cfg.robot, LaserScan.STREAM), self._on_scan)

    def _on_odom(self, r: Received[Odometry]) -> None:
        with self._lock:
            self._odom = r.msg

    def _on_scan(self, r: Received[LaserScan]) -> None:
        t0 = time.perf_counter()
        scan = r.msg
        with self._lock:
            odom = self._odom
        if odom is None:
            return  # no pose yet: tracks would be in the wrong frame
        if abs(scan.stamp_ns - odom.stamp_ns) / 1e9 > self.config.max_odom_age_s:
            self.stale += 1
        self.pub.publish(track_scan(self.tracker, scan, odom))
        self.scans += 1
        self.latency_ms.append((time.perf_counter() - t0) * 1e3)
        if len(self.latency_ms) > 1000:
            del self.latency_ms[:500]

    def detail(self) -> dict[str, float]:
        lat = np.asarray(getattr(self, "latency_ms", []) or [0.0])
        return {"scans": float(getattr(self, "scans", 0)), "stale_odometry": float(getattr(self, "stale", 0)),
                "scan_ms_p50": float(np.percentile(lat, 50)), "scan_ms_p99": float(np.percentile(lat, 99))}
