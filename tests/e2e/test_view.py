"""``splc view`` beside ``splc up sim-live --record``: a Foxglove WebSocket client receives and decodes every
channel; the recording exports to Foxglove MCAP and to a rosbag2 bag, and the bag imports back to the same tracks."""
from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tests.conftest import REPO, free_port
from tests.e2e.foxglove_ws import receive_from_every_channel

pytestmark = pytest.mark.e2e

LIVE_TOPICS = {"/tf", "/robot/odometry", "/robot/scene", "/goal", "/goal/scene", "/pedestrians/truth", "/pedestrians/tracked",
               "/scan", "/policy/action", "/cmd_vel", "/health"}


class Process:
    def __init__(self, args: list[str], cwd: Path) -> None:
        self.lines: list[str] = []
        self.proc = subprocess.Popen([sys.executable, "-m", "services.cli.main", *args], cwd=cwd, text=True,
                                     env={**os.environ, "PYTHONPATH": str(REPO), "PYTHONUNBUFFERED": "1"},
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip())

    def wait_for(self, text: str, timeout_s: float) -> None:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if any(text in line for line in self.lines):
                return
            assert self.proc.poll() is None, "\n".join(self.lines[-40:])
            time.sleep(0.1)
        raise AssertionError(f"no {text!r} within {timeout_s} s:\n" + "\n".join(self.lines[-40:]))

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.proc.kill()


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """sim-live with --record and splc view; a Foxglove client's take of every channel, and the recording."""
    tmp = tmp_path_factory.mktemp("view")
    up = Process(["up", "sim-live", "--run-dir", str(tmp / "run"), "--record", str(tmp / "rec")], tmp)
    port = free_port()
    view = Process(["view", "--port", str(port)], tmp)
    try:
        up.wait_for("services healthy", 180)
        view.wait_for("Foxglove WebSocket on ws://127.0.0.1:", 60)
        time.sleep(1.5)  # a goal (1 Hz) and a first track have been shown
        t0 = time.monotonic()
        channels = receive_from_every_channel(f"ws://127.0.0.1:{port}", within_s=5.0, want=LIVE_TOPICS)
        took = time.monotonic() - t0
        time.sleep(2.0)
    finally:
        view.stop()
        up.stop()
    assert up.proc.returncode == 0, "\n".join(up.lines[-30:])
    return {"channels": channels, "took": took, "recording": tmp / "rec", "tmp": tmp}


def test_a_foxglove_client_gets_every_channel_of_sim_live_within_5_s(live: dict) -> None:
    channels, took = live["channels"], live["took"]
    missing = LIVE_TOPICS - {t for t, c in channels.items() if c.messages}
    assert not missing, f"no message on {sorted(missing)} within 5 s; advertised {sorted(channels)}"
    assert took < 5.0
    for topic, ch in channels.items():
        assert ch.encoding == "protobuf" and ch.schema_name.startswith("foxglove."), (topic, ch.schema_name)
    scan = channels["/scan"].messages[-1]
    assert len(scan.ranges) == 360 and scan.end_angle > scan.start_angle
    odom = channels["/robot/odometry"].messages[-1]
    assert odom.frame_id == "odom" and odom.body_frame_id == "base_link"
    truth = channels["/pedestrians/truth"].messages[-1]
    assert len(truth.entities) >= 1 and all(e.frame_id == "odom" and e.cylinders for e in truth.entities)
    assert {t.child_frame_id for m in channels["/tf"].messages for t in m.transforms} >= {"base_link"}
    assert any("up" in m.message for m in channels["/health"].messages)


def splc(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "services.cli.main", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=600, env={**os.environ, "PYTHONPATH": str(REPO)})


def foxglove_channels(path: Path) -> dict[str, tuple[str, str, int]]:
    """topic -> (schema name, message encoding, messages), read with the mcap package."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    return {c.topic: (summary.schemas[c.schema_id].name, c.message_encoding, summary.statistics.channel_message_counts[c.id])
            for c in summary.channels.values()}


def test_the_sim_live_recording_exports_to_foxglove(live: dict) -> None:
    from mcap.reader import make_reader

    files = sorted(live["recording"].glob("*.mcap"))
    assert files
    for f in files:  # stopped by a signal, the recorder still finished the file: summary and all
        with open(f, "rb") as fh:
            summary = make_reader(fh).get_summary()
        assert summary is not None and summary.statistics is not None and summary.statistics.message_count > 0
        assert {"splc/sim0/scan", "splc/sim0/odom", "splc/sim0/cmd_vel"} <= {c.topic for c in summary.channels.values()}
    out = live["tmp"] / "live-foxglove.mcap"
    res = splc("export", "foxglove", str(live["recording"]), "-o", str(out), "--json", cwd=live["tmp"])
    assert res.returncode == 0, res.stderr
    channels = foxglove_channels(out)
    assert set(channels) >= {"/tf", "/robot/odometry", "/scan", "/pedestrians/truth", "/pedestrians/tracked", "/cmd_vel", "/goal"}
    assert all(schema.startswith("foxglove.") and enc == "protobuf" and n > 0 for schema, enc, n in channels.values()), channels


def job_logs(run: Path, lines: int = 15) -> str:
    """The last lines of every service log of a job's run directory: what a failed job assertion shows."""
    return "\n".join(f"--- {log.name}\n" + "\n".join(log.read_text(errors="replace").splitlines()[-lines:])
                     for log in sorted((run / "logs").glob("*.log")))


def test_a_collect_recording_exports_one_scene_per_world_or_one_episode(tmp_path: Path) -> None:
    res = splc("collect", "--transitions", "3000", "--worlds", "8", "--out", str(tmp_path / "c"), "--no-progress", "--json",
               cwd=tmp_path)
    assert res.returncode == 0, res.stdout + res.stderr + job_logs(tmp_path / "c" / "run")
    every = tmp_path / "worlds.mcap"
    assert splc("export", "foxglove", str(tmp_path / "c" / "recordings"), "-o", str(every), cwd=tmp_path).returncode == 0
    channels = foxglove_channels(every)
    assert channels["/worlds/scene"][0] == "foxglove.SceneUpdate" and channels["/episodes"][0] == "foxglove.Log"
    assert all(schema.startswith("foxglove.") for schema, _e, _n in channels.values())
    one = tmp_path / "episode3.mcap"
    info = splc("export", "foxglove", str(tmp_path / "c" / "recordings"), "-o", str(one), "--episode", "3", "--json", cwd=tmp_path)
    import json

    counts = json.loads(info.stdout)["messages"]
    assert counts["splc.EpisodeEvent"] == 2  # its start and its end
    assert 0 < foxglove_channels(one)["/worlds/scene"][2] < channels["/worlds/scene"][2]


def test_rosbag2_export_reads_back_with_rosbags_and_imports_to_the_same_tracks(live: dict) -> None:
    import numpy as np
    from rosbags.rosbag2 import Reader

    from adapters.recording import iter_contracts
    from adapters.turtlebot.cdr import typestore
    from contracts import LaserScan, Odometry
    from services.leg_tracker.service import track_recording

    tmp, rec = live["tmp"], live["recording"]
    bag = tmp / "bag"
    res = splc("export", "rosbag2", str(rec), "-o", str(bag), "--json", cwd=tmp)
    assert res.returncode == 0, res.stderr
    scans = [m for _r, m in iter_contracts([rec], LaserScan)]
    odoms = [m for _r, m in iter_contracts([rec], Odometry)]
    store = typestore("jazzy")
    with Reader(bag) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types == {**types, "/scan": "sensor_msgs/msg/LaserScan", "/odom": "nav_msgs/msg/Odometry", "/tf": "tf2_msgs/msg/TFMessage",
                         "/cmd_vel": "geometry_msgs/msg/TwistStamped", "/pedestrians/truth": "visualization_msgs/msg/MarkerArray"}
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts["/scan"] == len(scans) and counts["/odom"] == len(odoms) and counts["/tf"] == len(odoms)
        first_scan = next(store.deserialize_cdr(d, c.msgtype) for c, _t, d in reader.messages() if c.topic == "/scan")
        first_odom = next(store.deserialize_cdr(d, c.msgtype) for c, _t, d in reader.messages() if c.topic == "/odom")
    assert np.array_equal(np.asarray(first_scan.ranges), scans[0].ranges)  # +inf (no return) kept as ROS's +inf
    assert first_scan.header.stamp.sec * 10**9 + first_scan.header.stamp.nanosec == scans[0].stamp_ns
    assert (first_odom.pose.pose.position.x, first_odom.pose.pose.position.y) == (odoms[0].x, odoms[0].y)

    back = tmp / "imported.mcap"
    assert splc("import", "rosbag2", str(bag), "-o", str(back), cwd=tmp).returncode == 0
    original, imported = track_recording([rec]), track_recording([back])
    assert len(original) == len(scans) and sum(len(p.ids) for p in original) > 0
    assert len(imported) == len(original)
    for a, b in zip(original, imported):  # yaw goes through a quaternion: positions agree to 1e-6 m, ids exactly
        assert a.stamp_ns == b.stamp_ns and np.array_equal(a.ids, b.ids)
        np.testing.assert_allclose(b.position, a.position, atol=1e-6)


def test_bad_files_on_the_command_line_are_one_line_and_exit_2(live: dict, tmp_path: Path) -> None:
    rec = next(live["recording"].glob("*.mcap"))
    (tmp_path / "not.mcap").write_bytes(b"hello, not an mcap")
    (tmp_path / "precious.txt").write_text("keep me")
    cases = [
        ("export", "foxglove", str(tmp_path / "missing.mcap"), "-o", str(tmp_path / "a.mcap")),
        ("export", "foxglove", str(tmp_path / "not.mcap"), "-o", str(tmp_path / "a.mcap")),
        ("export", "foxglove", str(rec), "-o", str(tmp_path / "precious.txt")),
        ("export", "rosbag2", str(rec), "-o", str(rec)),
        ("import", "rosbag2", str(tmp_path), "-o", str(tmp_path / "b.mcap")),
    ]
    for args in cases:
        res = splc(*args, cwd=tmp_path)
        assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1 and not res.stdout, (args, res.stdout, res.stderr)
    assert (tmp_path / "precious.txt").read_text() == "keep me" and not (tmp_path / "a.mcap").exists()
    assert not (tmp_path / "b.mcap").exists()
