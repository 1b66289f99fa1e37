"""The realtime simulator's LiDAR into the leg tracker service: tracked pedestrians near the truth."""
from __future__ import annotations

import signal
from typing import Callable

import numpy as np
import pytest

from adapters.bus import Bus, BusConfig
from contracts import Pedestrians, keys
from tests.conftest import start_service, wait_for, wait_healthy

pytestmark = pytest.mark.e2e


def test_tracks_follow_the_simulated_pedestrians(open_bus: Callable[[], Bus], bus_config: BusConfig) -> None:
    bus = open_bus()
    truth: list[Pedestrians] = []
    tracked: list[Pedestrians] = []
    bus.subscribe(Pedestrians, keys.stream("sim0", "peds/truth"), lambda r: truth.append(r.msg))
    bus.subscribe(Pedestrians, keys.stream("sim0", "peds/tracked"), lambda r: tracked.append(r.msg))
    sim = start_service("sim", bus_config, "--stepping", "realtime", "--realtime-speed", "2", "--seed-plan", "test")
    tracker = start_service("leg_tracker", bus_config)
    try:
        wait_healthy(bus, "sim", 60)
        wait_healthy(bus, "leg_tracker", 60)
        wait_for(lambda: sum(len(t.ids) > 0 for t in tracked) >= 8, 40, "scans with confirmed tracks")
        errors = []
        for msg in tracked[-6:]:
            gt = min(truth, key=lambda g: abs(g.stamp_ns - msg.stamp_ns))
            for p in msg.position:
                errors.append(np.min(np.linalg.norm(gt.position - p, axis=1)))
        assert errors and np.median(errors) < 0.5
        assert all(m.source == "tracker" and m.frame_id == "odom" for m in tracked)
    finally:
        for p in (tracker, sim):
            p.send_signal(signal.SIGTERM)
        assert tracker.wait(timeout=30) == 0 and sim.wait(timeout=30) == 0
