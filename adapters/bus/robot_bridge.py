"""Any robot port onto the bus: odometry, scans, pedestrians and goal out, velocity commands in.

The same loop serves the simulated robot (``services.sim --stepping realtime``)
and the TurtleBot adapter, so the rest of the system cannot tell them apart.

Streams are polled at their rates (a simulated robot renders a reading when
asked). A port whose readings arrive on their own (the TurtleBot: /scan and
/odom over Zenoh) calls :meth:`RobotBridge.notify` on arrival instead, and the
loop publishes that reading at once: polling a 5.5 Hz scan at 5.5 Hz would add
up to a whole scan period (182 ms) of delay before the tracker saw it. A
reading is never published twice (same stamp), whichever way it was found.

The bridge is the last hop before the base, so it keeps two promises of its own,
whatever happens upstream: when the velocity commands stop (a frozen or dead
actuation service) for ``cmd_timeout_s``, it commands zero once; and a
``StopCommand`` on ``splc/control/<robot>/stop`` zeroes the base and holds it
(commands are ignored) until a release, exactly as the actuation service does.
Neither waits for the base's own command timeout (0.5 s on a Create 3).
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np

from adapters.bus import Bus, Received
from contracts import LaserScan, NavGoal, Odometry, Pedestrians, StopCommand, VelocityCommand, keys
from splc_domain.robot_port import RobotPort, Twist2D


@dataclass(frozen=True)
class BridgeRates:
    odom_hz: float = 20.0
    scan_hz: float = 5.5
    peds_hz: float = 10.0
    goal_hz: float = 1.0


CMD_TIMEOUT_S = 0.3
"""Zero the base when no velocity command came for this long: the actuation service sends one every control
cycle (50 Hz), so 15 missed cycles mean it is frozen or gone."""


class RobotBridge:
    def __init__(self, bus: Bus, port: RobotPort, robot: str, rates: BridgeRates = BridgeRates(),
                 odom_frame: str = "odom", laser_frame: str = "laser", cmd_timeout_s: float = CMD_TIMEOUT_S) -> None:
        self.bus, self.port, self.rates, self.cmd_timeout_s = bus, port, rates, cmd_timeout_s
        self.odom_frame, self.laser_frame = odom_frame, laser_frame
        self.odom_pub = bus.publisher(Odometry, keys.stream(robot, Odometry.STREAM))
        self.scan_pub = bus.publisher(LaserScan, keys.stream(robot, LaserScan.STREAM))
        self.peds_pub = bus.publisher(Pedestrians, keys.stream(robot, "peds/truth"))
        self.goal_pub = bus.publisher(NavGoal, keys.stream(robot, NavGoal.STREAM))
        bus.subscribe(VelocityCommand, keys.stream(robot, VelocityCommand.STREAM), self._on_cmd)
        bus.subscribe(StopCommand, keys.stop(robot), self._on_stop)
        self.commands = 0
        self.cmd_timeouts = 0  # times the commands stopped while the base was moving
        self.ignored_while_stopped = 0
        self._cmd_lock = threading.Lock()
        self._last_cmd = time.monotonic()
        self._moving = False  # the last command sent to the base was not zero
        self._stop_latched = False
        self.published = {"odom": 0, "scan": 0, "peds": 0, "goal": 0}
        self._episode = 0
        self._last_stamp: dict[str, float] = {}  # a real robot's reading may not have changed since the last poll
        self._wake = threading.Event()
        self._pending: set[str] = set()
        self._pending_lock = threading.Lock()

    def _on_cmd(self, r: Received[VelocityCommand]) -> None:
        c = r.msg
        with self._cmd_lock:
            self._last_cmd = time.monotonic()
            if self._stop_latched:
                self.ignored_while_stopped += 1
                return
            twist = Twist2D(c.linear_x, c.linear_y, c.angular_z)
            self.port.command(twist)
            self._moving = twist != Twist2D.zero()
            self.commands += 1

    def _on_stop(self, r: Received[StopCommand]) -> None:
        with self._cmd_lock:
            self._stop_latched = r.msg.stop
            if r.msg.stop:
                self.port.command(Twist2D.zero())
                self._moving = False

    def _watch_commands(self) -> None:
        """Zero the base once when its commands have stopped coming while it moves."""
        with self._cmd_lock:
            if self._moving and time.monotonic() - self._last_cmd > self.cmd_timeout_s:
                self.port.command(Twist2D.zero())
                self._moving = False
                self.cmd_timeouts += 1

    def counters(self) -> dict[str, float]:
        """For a status reply: commands passed to the base, deadlines missed, commands held back by a stop."""
        return {"commands": float(self.commands), "cmd_timeouts": float(self.cmd_timeouts),
                "ignored_while_stopped": float(self.ignored_while_stopped), "stop_latched": float(self._stop_latched),
                **{f"published/{k}": float(v) for k, v in self.published.items()}}

    def notify(self, what: str) -> None:
        """A new ``odom`` or ``scan`` reading has arrived (any thread): the loop publishes it at once."""
        with self._pending_lock:
            self._pending.add(what)
        self._wake.set()

    def set_episode(self, episode: int) -> None:
        self._episode = episode

    def _publish(self, what: str) -> None:
        ns = time.time_ns()
        if what == "odom":
            o = self.port.odometry()
            if o is None or self._seen("odom", o.stamp_s):
                return
            self.odom_pub.publish(Odometry(stamp_ns=int(o.stamp_s * 1e9), frame_id=self.odom_frame, x=o.x, y=o.y,
                                           yaw=o.yaw, vx=o.vx, vy=o.vy, wz=o.wz))
        elif what == "scan":
            s = self.port.scan()
            if s is None or self._seen("scan", s.stamp_s):
                return
            self.scan_pub.publish(LaserScan(stamp_ns=int(s.stamp_s * 1e9), frame_id=self.laser_frame, angle_min=s.angle_min,
                                            angle_increment=s.angle_increment, range_min=s.range_min, range_max=s.range_max,
                                            scan_time=s.scan_time, ranges=np.asarray(s.ranges, dtype=np.float32)))
        elif what == "peds":
            p = self.port.pedestrians()
            if p is None:
                return
            n = len(p.ids)
            self.peds_pub.publish(Pedestrians(stamp_ns=int(p.stamp_s * 1e9), frame_id=self.odom_frame, source="truth",
                                              ids=p.ids, position=p.position, velocity=p.velocity,
                                              covariance=np.zeros((n, 4, 4), dtype=np.float32), radius=p.radius))
        elif what == "goal":
            g = self.port.goal()
            if g is None:
                return
            self.goal_pub.publish(NavGoal(stamp_ns=ns, frame_id=self.odom_frame, x=g[0], y=g[1], tolerance=g[2],
                                          episode=self._episode))
        self.published[what] += 1

    def _seen(self, what: str, stamp: float) -> bool:
        if self._last_stamp.get(what) == stamp:
            return True
        self._last_stamp[what] = stamp
        return False

    def run(self, stopping: threading.Event) -> None:
        """Publish each stream at its rate, and each notified reading at once, until ``stopping`` is set."""
        periods = {"odom": 1 / self.rates.odom_hz, "scan": 1 / self.rates.scan_hz,
                   "peds": 1 / self.rates.peds_hz, "goal": 1 / self.rates.goal_hz}
        due = {k: time.monotonic() for k in periods}
        while not stopping.is_set():
            with self._pending_lock:
                pending, self._pending = self._pending, set()
            for what in periods:  # odometry before the scan: the tracker pairs a scan with the newest odometry
                if what in pending:
                    self._publish(what)
            now = time.monotonic()
            for what, t in due.items():
                if now >= t:
                    self._publish(what)
                    due[what] = max(t + periods[what], now)  # never burst to catch up
            self._watch_commands()
            # woken by notify() or the next poll; at least every 50 ms, for ``stopping`` and the command deadline
            if self._wake.wait(min(0.05, max(0.0, min(due.values()) - time.monotonic()))):
                self._wake.clear()
