"""The robot bridge, last hop before the base, stops it by itself (issue 15, point 9): when the commands stop
coming (a frozen actuation service) and on a StopCommand, which it holds until a release."""
from __future__ import annotations

import threading
import time
from typing import Callable

import pytest

from adapters.bus import Bus
from adapters.bus.robot_bridge import RobotBridge
from contracts import StopCommand, VelocityCommand, keys
from splc_domain.robot_port import OdometryReading, PedestrianReading, RobotPort, ScanReading, Twist2D
from tests.conftest import wait_for

pytestmark = pytest.mark.integration


class RecordingBase(RobotPort):
    """A base that only remembers what it was told, and when."""

    def __init__(self) -> None:
        self.commands: list[tuple[float, Twist2D]] = []

    def start(self) -> None: ...
    def stop(self) -> None: ...
    def odometry(self) -> OdometryReading | None: return None
    def scan(self) -> ScanReading | None: return None
    def pedestrians(self) -> PedestrianReading | None: return None

    def command(self, twist: Twist2D) -> None:
        self.commands.append((time.monotonic(), twist))

    def last(self) -> Twist2D | None:
        return self.commands[-1][1] if self.commands else None


def test_the_base_is_zeroed_when_commands_stop_and_held_by_a_stop(open_bus: Callable[[], Bus]) -> None:
    bus, controller = open_bus(), open_bus()
    base = RecordingBase()
    bridge = RobotBridge(bus, base, "r1", cmd_timeout_s=0.2)
    stopping = threading.Event()
    loop = threading.Thread(target=bridge.run, args=(stopping,), daemon=True)
    loop.start()
    cmd = controller.publisher(VelocityCommand, keys.stream("r1", VelocityCommand.STREAM))
    stop = controller.publisher(StopCommand, keys.stop("r1"))
    assert cmd.wait_for_subscribers(10) and stop.wait_for_subscribers(10)
    try:
        forward = VelocityCommand(stamp_ns=1, linear_x=0.3, linear_y=0.0, angular_z=0.1)
        for _ in range(20):  # 50 Hz, as the actuation service sends
            cmd.publish(forward)
            time.sleep(0.02)
        wait_for(lambda: base.last() == Twist2D(0.3, 0.0, 0.1), 5, "the commands reach the base")
        last_sent = time.monotonic()  # then the controller freezes
        wait_for(lambda: base.last() == Twist2D.zero(), 2, "the base zeroed after the commands stopped")
        zeroed_after = base.commands[-1][0] - last_sent
        print(f"zeroed {zeroed_after * 1000:.0f} ms after the last command (deadline 200 ms)")
        assert 0.15 < zeroed_after < 0.5 and bridge.cmd_timeouts == 1

        cmd.publish(forward)
        wait_for(lambda: base.last() == Twist2D(0.3, 0.0, 0.1), 5, "moving again")
        stop.publish(StopCommand(stamp_ns=2, stop=True, reason="test"))
        wait_for(lambda: base.last() == Twist2D.zero(), 2, "zeroed by the stop")
        n = len(base.commands)
        for _ in range(10):
            cmd.publish(forward)
            time.sleep(0.02)
        wait_for(lambda: bridge.ignored_while_stopped >= 5, 5, "commands held back while stopped")
        assert len(base.commands) == n  # nothing reached the base while the stop held
        stop.publish(StopCommand(stamp_ns=3, stop=False, reason="test"))
        time.sleep(0.2)
        cmd.publish(forward)
        wait_for(lambda: base.last() == Twist2D(0.3, 0.0, 0.1), 5, "released")
    finally:
        stopping.set()
        loop.join(timeout=5)
