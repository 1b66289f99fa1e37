"""ROS-over-Zenoh keys of both mappings, the RIHS01 hashes, and the 33-byte rmw_zenoh attachment (also over real Zenoh)."""
from __future__ import annotations

import time
from typing import Callable

import pytest
import zenoh

from adapters.bus import Bus
from adapters.turtlebot.cdr import LASER_SCAN, ODOMETRY, TWIST, TWIST_STAMPED, RosCodec
from adapters.turtlebot.link import RosPublisher, RosSubscriber
from adapters.turtlebot.ros_keys import (ATTACHMENT_SIZE, AttachmentStamper, RmwAttachment, RosMapping, RosMappingError,
                                         SequenceGaps, dds_type_name, rihs01, type_hash)
from splc_domain.robot_port import Twist2D
from tests.conftest import wait_for

pytestmark = pytest.mark.integration

# From the shared ecosystem notes (computed there with rosbags and cross-checked).
ECOSYSTEM_RIHS01 = {
    TWIST: "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a",
    TWIST_STAMPED: "RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64",
    LASER_SCAN: "RIHS01_64c191398013af96509d518dac71d5164f9382553fce5c1f8cca5be7924bd828",
    ODOMETRY: "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0",
}


@pytest.mark.parametrize("msgtype", sorted(ECOSYSTEM_RIHS01))
@pytest.mark.parametrize("distro", ["jazzy", "humble"])
def test_rosbags_rihs01_equals_the_documented_hashes(msgtype: str, distro: str) -> None:
    assert rihs01(msgtype, distro) == ECOSYSTEM_RIHS01[msgtype]


def test_type_names_and_hash_chunks() -> None:
    assert dds_type_name(LASER_SCAN) == "sensor_msgs::msg::dds_::LaserScan_"
    assert dds_type_name(TWIST_STAMPED) == "geometry_msgs::msg::dds_::TwistStamped_"
    assert dds_type_name(ODOMETRY) == "nav_msgs::msg::dds_::Odometry_"
    assert type_hash(TWIST, "jazzy") == ECOSYSTEM_RIHS01[TWIST]
    assert type_hash(TWIST, "humble") == "TypeHashNotSupported"
    with pytest.raises(ValueError, match="msgtype"):
        dds_type_name("LaserScan")


def test_rmw_zenoh_keys() -> None:
    m = RosMapping("rmw_zenoh")
    assert m.key("/cmd_vel", TWIST) == f"0/cmd_vel/geometry_msgs::msg::dds_::Twist_/{ECOSYSTEM_RIHS01[TWIST]}"
    assert m.key("scan", LASER_SCAN) == f"0/scan/sensor_msgs::msg::dds_::LaserScan_/{ECOSYSTEM_RIHS01[LASER_SCAN]}"
    ns = RosMapping("rmw_zenoh", domain_id=7, namespace="/tb4")
    assert ns.key("/odom", ODOMETRY) == f"7/tb4/odom/nav_msgs::msg::dds_::Odometry_/{ECOSYSTEM_RIHS01[ODOMETRY]}"
    humble = RosMapping("rmw_zenoh", namespace="tb4", distro="humble")
    assert humble.key("/cmd_vel", TWIST_STAMPED) == "0/tb4/cmd_vel/geometry_msgs::msg::dds_::TwistStamped_/TypeHashNotSupported"
    assert m.needs_attachment and not RosMapping().needs_attachment


def test_bridge_keys() -> None:
    assert RosMapping().key("/scan", LASER_SCAN) == "scan"
    assert RosMapping(namespace="/tb4").key("/cmd_vel", TWIST) == "tb4/cmd_vel"
    assert RosMapping(namespace="/tb4", bridge_namespace="bot1").key("odom", ODOMETRY) == "bot1/tb4/odom"
    assert RosMapping(namespace="/tb4").ros_name("scan") == "/tb4/scan"


@pytest.mark.parametrize("kwargs, field", [
    ({"kind": "dds"}, "kind"), ({"domain_id": 300}, "domain_id"), ({"domain_id": True}, "domain_id"),
    ({"namespace": "/tb-4"}, "namespace"), ({"namespace": "/4tb"}, "namespace"), ({"distro": "iron"}, "distro"),
    ({"kind": "rmw_zenoh", "bridge_namespace": "bot1"}, "bridge_namespace"),
])
def test_bad_mappings_name_the_field(kwargs: dict[str, object], field: str) -> None:
    with pytest.raises(RosMappingError, match=f"^{field}:"):
        RosMapping(**kwargs)  # type: ignore[arg-type]


def test_attachment_is_33_bytes_and_parses_back() -> None:
    gid = bytes(range(16))
    raw = RmwAttachment(42, 1_700_000_000_123_456_789, gid).to_bytes()
    assert len(raw) == ATTACHMENT_SIZE == 33
    # int64 LE seq, int64 LE ns, LEB128 length 16, then the GID bytes (Zenoh's serialisation format).
    assert raw[:8] == (42).to_bytes(8, "little") and raw[8:16] == (1_700_000_000_123_456_789).to_bytes(8, "little")
    assert raw[16] == 16 and raw[17:] == gid
    assert RmwAttachment.parse(raw) == RmwAttachment(42, 1_700_000_000_123_456_789, gid)
    assert RmwAttachment.parse(zenoh.ZBytes(raw)) == RmwAttachment.parse(raw)
    stamper = AttachmentStamper(gid)
    first, second = RmwAttachment.parse(stamper.next()), RmwAttachment.parse(stamper.next(5))
    assert first is not None and second is not None
    assert (first.seq, second.seq, second.timestamp_ns, second.gid) == (1, 2, 5, gid)
    assert abs(first.timestamp_ns - time.time_ns()) < 5e9


@pytest.mark.parametrize("bad", [None, b"", b"\x00" * 32, b"\x00" * 34, b"x" * 33,
                                 (1).to_bytes(8, "little") * 2 + b"\x0f" + bytes(16)])
def test_malformed_attachments_are_rejected(bad: bytes | None) -> None:
    assert RmwAttachment.parse(bad) is None


def test_sequence_gaps_are_counted_per_gid() -> None:
    gaps = SequenceGaps()
    a, b = bytes(16), bytes([1]) * 16
    for seq, gid in ((1, a), (2, a), (5, a), (1, b), (3, b)):
        gaps.observe(RmwAttachment(seq, 0, gid))
    assert gaps.lost == 3


def test_rmw_zenoh_sample_round_trips_cdr_and_attachment_over_zenoh(open_bus: Callable[[], Bus]) -> None:
    tx, rx = open_bus(), open_bus()
    m = RosMapping("rmw_zenoh", namespace="/tb4")
    codec = RosCodec()
    got: list[tuple[Twist2D, RmwAttachment | None, str]] = []
    raw_seen: list[tuple[str, bytes | None]] = []
    key = m.key("/cmd_vel", TWIST_STAMPED)
    raw_sub = rx.session.declare_subscriber(key, lambda s: raw_seen.append(
        (str(s.key_expr), s.attachment.to_bytes() if s.attachment is not None else None)))
    sub = RosSubscriber(rx.session, m, "/cmd_vel", TWIST_STAMPED,
                        lambda p, a, _n: got.append((codec.decode_twist(p, TWIST_STAMPED), a, p[:4].hex())), strict=True)
    pub = RosPublisher(tx.session, m, "/cmd_vel", TWIST_STAMPED, gid=b"G" * 16)
    wait_for(pub.matching, 10, "subscriber match")
    # one sample in flight at a time: the publisher is express with congestion control DROP (cmd_vel must never
    # queue behind a stall), so a burst on a starved CPU may be dropped by design, which is not what this test checks
    for i in range(3):
        pub.put(codec.encode_twist(Twist2D(0.1 * i, 0.0, -0.2), TWIST_STAMPED, stamp_ns=1000 + i), timestamp_ns=1000 + i)
        wait_for(lambda n=i + 1: len(got) == n, 10, f"sample {i + 1} accepted")
    tx.session.put(key, codec.encode_twist(Twist2D(9.0, 0.0, 0.0), TWIST_STAMPED))  # no attachment: dropped
    wait_for(lambda: sub.counters.rejected == 1, 10, "1 rejected")
    assert len(got) == 3
    assert [g[0].linear_x for g in got] == pytest.approx([0.0, 0.1, 0.2])
    assert [(g[1].seq, g[1].timestamp_ns, g[1].gid) for g in got if g[1]] == [(i + 1, 1000 + i, b"G" * 16) for i in range(3)]
    assert all(g[2] == "00010000" for g in got)  # CDR little-endian encapsulation header
    assert raw_seen[0][0] == key and raw_seen[0][1] is not None and len(raw_seen[0][1]) == 33
    assert sub.counters.lost == 0 and sub.counters.errors == 0
    raw_sub.undeclare()
    sub.close()
    pub.close()
