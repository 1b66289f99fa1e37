"""The latency bench's causality trace (services.bench.latency_bench.trace) on hand-built traffic with known answers."""
from __future__ import annotations

import numpy as np
import pytest

from adapters.bus import RawSample
from adapters.bus.stamps import Stamp, pack_stamp
from adapters.turtlebot.cdr import TWIST, RosCodec
from contracts import LaserScan, Pedestrians, PolicyAction, VelocityCommand
from services.bench.latency_bench import TraceLog, trace
from splc_domain.robot_port import ScanReading, Twist2D

pytestmark = pytest.mark.unit
MS = 1_000_000
BASE = 1_700_000_000 * 1_000_000_000
CODEC = RosCodec("jazzy")
PUB = b"p" * 16


def _raw(payload: bytes, rx: int, stamp: Stamp | None = None) -> RawSample:
    return RawSample("k", payload, pack_stamp(stamp) if stamp else None, rx)


def _traffic(skip_expected_cmd: bool = False) -> tuple[TraceLog, int]:
    """One scan: ROS arrival t0, tracks at +3 ms, action at +5 ms; 50 Hz cycles at t0 + 2 + 20 k ms."""
    log = TraceLog()
    t0 = BASE + 100 * MS
    scan = ScanReading((t0 - 1 * MS) / 1e9, -3.14, 0.0175, 0.15, 12.0, 0.18, np.full(360, np.inf, dtype=np.float32))
    payload = CODEC.encode_scan(scan)
    header = int(CODEC.decode_scan(payload).stamp_s * 1e9)
    log.ros_scans.append((t0, payload))
    log.splc["scan"].append(_raw(LaserScan(stamp_ns=header, frame_id="laser", angle_min=-3.14, angle_increment=0.0175,
                                           range_min=0.15, range_max=12.0, scan_time=0.18,
                                           ranges=np.zeros(360, dtype=np.float32)).encode(), t0 + 1 * MS,
                                   Stamp(PUB, 0, t0 + 8 * MS // 10)))
    log.splc["tracked"].append(_raw(Pedestrians(stamp_ns=header, frame_id="odom", source="tracker", ids=np.zeros(0, np.int32),
                                                position=np.zeros((0, 2)), velocity=np.zeros((0, 2)),
                                                covariance=np.zeros((0, 4, 4), np.float32),
                                                radius=np.zeros(0, np.float32)).encode(), t0 + 3 * MS,
                                    Stamp(PUB, 0, t0 + 28 * MS // 10)))
    for pstamp, rx in ((header - 50 * MS, t0 - 40 * MS), (header, t0 + 5 * MS), (header, t0 + 60 * MS)):
        log.splc["action"].append(_raw(PolicyAction(stamp_ns=rx, kinematics="unicycle", action=np.array([1.0, 0.0]),
                                                    action_high=np.array([1.0, 1.0]), perception_stamp_ns=pstamp, policy="goal").encode(), rx,
                                       Stamp(PUB, 0, rx - 2 * MS // 10)))
    for seq in range(8):  # cycle starts t0 + 2, 22, 42, ... ms; published 0.5 ms later; forwarded 1 ms after that
        cycle = t0 + (2 + 20 * seq) * MS
        v = 0.1 + 0.01 * seq  # accelerating: every command differs
        log.splc["cmd"].append(_raw(VelocityCommand(stamp_ns=cycle, linear_x=v, linear_y=0.0, angular_z=0.0,
                                                    source="actuation:ok").encode(), cycle + MS,
                                    Stamp(PUB, seq, cycle + MS // 2)))
        if skip_expected_cmd and seq == 1:
            continue  # the robot bridge kept only the newest command and skipped this one
        log.ros_cmds.append((cycle + 3 * MS // 2, CODEC.encode_twist(Twist2D(v, 0.0, 0.0), TWIST)))
    return log, t0


def test_each_stage_is_traced_through_the_stamps() -> None:
    log, t0 = _traffic()
    stages, counts = trace(log, "jazzy", "Twist", (t0 - MS, t0 + MS))
    assert counts["scans"] == counts["traced"] == 1 and counts["ambiguous"] == 0
    # the action (t0 + 5) is first used by the cycle at t0 + 22, forwarded copy arrives at t0 + 23.5
    assert stages["scan_to_cmd"] == pytest.approx([23.5])
    assert stages["actuation_hold"] == pytest.approx([17.0]) and stages["action_to_cycle"] == pytest.approx([17.2])
    assert stages["processing"] == pytest.approx([6.5])
    assert stages["scan_to_action"] == pytest.approx([5.0])
    # stages end at publish times (attachments): scan 0.8, tracks 2.8, action 4.8 ms after t0
    assert stages["bridge_in"] == pytest.approx([0.8]) and stages["tracker"] == pytest.approx([2.0])
    assert stages["policy"] == pytest.approx([2.0]) and stages["action_hop"] == pytest.approx([0.2])
    assert stages["cmd_out"] == pytest.approx([1.5])
    parts = ("bridge_in", "tracker", "policy", "action_hop", "actuation_hold", "cmd_out")
    assert sum(stages[k][0] for k in parts) == pytest.approx(stages["scan_to_cmd"][0])
    assert stages["emulator_scan"] == pytest.approx([1.0], abs=1e-3)


def test_a_command_the_bridge_skipped_is_answered_by_the_next_one_forwarded() -> None:
    log, t0 = _traffic(skip_expected_cmd=True)
    stages, counts = trace(log, "jazzy", "Twist", (t0 - MS, t0 + MS))
    assert counts["traced"] == 1
    assert stages["scan_to_cmd"] == pytest.approx([43.5])  # the next cycle's copy: what the robot actually got
    assert stages["actuation_hold"] == pytest.approx([17.0])


def test_scans_outside_the_window_or_without_tracks_are_counted() -> None:
    log, t0 = _traffic()
    assert trace(log, "jazzy", "Twist", (t0 + MS, t0 + 2 * MS))[1]["scans"] == 0
    log.splc["tracked"].clear()
    stages, counts = trace(log, "jazzy", "Twist", (t0 - MS, t0 + MS))
    assert counts["no_tracks"] == 1 and counts["traced"] == 0 and stages["scan_to_cmd"] == []


def test_an_action_triggered_cycle_that_starts_before_the_bench_sees_the_action_is_credited() -> None:
    """The actuation service reacts to the action (published t0 + 4.8) at t0 + 4.9, before the bench's copy (t0 + 5)."""
    log, t0 = _traffic()
    cycle = t0 + 49 * MS // 10
    log.splc["cmd"].append(_raw(VelocityCommand(stamp_ns=cycle, linear_x=0.5, linear_y=0.0, angular_z=0.0,
                                                source="actuation:ok").encode(), cycle + MS, Stamp(PUB, 100, cycle + MS // 2)))
    log.ros_cmds.append((cycle + 3 * MS // 2, CODEC.encode_twist(Twist2D(0.5, 0.0, 0.0), TWIST)))
    stages, counts = trace(log, "jazzy", "Twist", (t0 - MS, t0 + MS))
    assert counts["traced"] == 1
    assert stages["scan_to_cmd"] == pytest.approx([6.4])  # not the next tick's copy at t0 + 23.5
    assert stages["actuation_hold"] == pytest.approx([0.0])  # the actuation process had it by its cycle's start
    assert stages["action_to_cycle"] == pytest.approx([0.1]) and stages["action_hop"] == pytest.approx([0.1])
    parts = ("bridge_in", "tracker", "policy", "action_hop", "actuation_hold", "cmd_out")
    assert sum(stages[k][0] for k in parts) == pytest.approx(stages["scan_to_cmd"][0])
