"""Zenoh key expressions of ROS 2 topics, and the rmw_zenoh attachment. The ONE place ROS keys are built.

ROS topics live in a namespace of their own, apart from the SPLC scheme of
:mod:`contracts.keys`. Two mappings put a ROS topic on Zenoh:

``bridge`` (zenoh-bridge-ros2dds / zenoh-plugin-ros2dds on the robot)
    key = ``[<bridge namespace>/]<fully qualified topic without leading />``,
    e.g. ``scan``, ``tb4/scan`` or ``bot1/tb4/cmd_vel``. Payload: raw CDR; no
    type in the key and no attachment.

``rmw_zenoh`` (rmw_zenoh_cpp, ``RMW_IMPLEMENTATION=rmw_zenoh_cpp``)
    key = ``<domain id>/<fully qualified topic without leading />/<DDS type>/<type hash>``,
    e.g. ``0/cmd_vel/geometry_msgs::msg::dds_::Twist_/RIHS01_9c45...``. The
    type hash is RIHS01 on Jazzy and later; Humble builds write the literal
    ``TypeHashNotSupported``. Every sample carries a 33-byte attachment
    (int64 sequence number, int64 source time in ns, 16-byte publisher GID,
    in Zenoh's serialisation format); rmw_zenoh drops samples without it.

The fully qualified topic is the robot's ROS namespace joined with the topic:
namespace ``/tb4`` and topic ``/scan`` (or ``scan``) give ``/tb4/scan``. The
namespace is applied to absolute topics too, because a namespaced TurtleBot 4
publishes ``/tb4/scan``, not ``/scan``.
"""
from __future__ import annotations

import os
import re
import threading
import time
from dataclasses import dataclass
from functools import cache

import zenoh
import zenoh.ext

from adapters.turtlebot.cdr import DISTROS, MESSAGE_TYPES, typestore
from contracts.errors import SplcError

MAPPINGS = ("bridge", "rmw_zenoh")
HASH_NOT_SUPPORTED = "TypeHashNotSupported"
GID_SIZE = 16
ATTACHMENT_SIZE = 33  # 8 (seq) + 8 (ns) + 1 (length 16, LEB128) + 16 (GID)

_NAME_TOKEN = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_MSGTYPE = re.compile(r"^([A-Za-z][A-Za-z0-9_]*)/(msg|srv|action)/([A-Za-z][A-Za-z0-9_]*)$")


class RosMappingError(SplcError, ValueError):
    """An invalid ROS mapping setting; the message starts with the field's name."""


def normalise_ros_name(value: str, field: str, allow_empty: bool) -> str:
    """Normalise a ROS name to ``/a/b`` (or ``""``); every token must be a ROS name token."""
    if not isinstance(value, str):
        raise RosMappingError(f"{field}: expected a string, got {value!r}")
    stripped = value.strip("/")
    if not stripped:
        if allow_empty:
            return ""
        raise RosMappingError(f"{field}: must not be empty")
    for token in stripped.split("/"):
        if not _NAME_TOKEN.match(token):
            raise RosMappingError(f"{field}: {value!r} is not a ROS name (tokens of [A-Za-z0-9_], not starting with a digit)")
    return "/" + stripped


def dds_type_name(msgtype: str) -> str:
    """``sensor_msgs/msg/LaserScan`` -> ``sensor_msgs::msg::dds_::LaserScan_`` (the DDS mangling rmw_zenoh keeps)."""
    m = _MSGTYPE.match(msgtype)
    if not m:
        raise ValueError(f"msgtype: {msgtype!r} is not a ROS type name like sensor_msgs/msg/LaserScan")
    pkg, kind, name = m.groups()
    return f"{pkg}::{kind}::dds_::{name}_"


@cache
def rihs01(msgtype: str, distro: str = "jazzy") -> str:
    """The RIHS01 type hash of a message, computed by rosbags from the distro's definition."""
    return str(typestore(distro).hash_rihs01(msgtype))


def type_hash(msgtype: str, distro: str = "jazzy") -> str:
    """The hash chunk of an rmw_zenoh key: RIHS01 on Jazzy, ``TypeHashNotSupported`` on Humble."""
    if distro not in DISTROS:
        raise RosMappingError(f"distro: {distro!r} is not one of {list(DISTROS)}")
    return HASH_NOT_SUPPORTED if distro == "humble" else rihs01(msgtype, distro)


@dataclass(frozen=True)
class RosMapping:
    """How ROS 2 topics of one robot appear on Zenoh."""

    kind: str = "bridge"
    """``bridge`` (zenoh-bridge-ros2dds: plain topic keys, raw CDR) or ``rmw_zenoh`` (typed keys, attachment)."""
    domain_id: int = 0
    """ROS_DOMAIN_ID; the first key chunk under rmw_zenoh (the bridge's domain is its own setting)."""
    namespace: str = ""
    """The robot's ROS namespace, e.g. ``/tb4``; empty for none."""
    distro: str = "jazzy"
    """``jazzy`` (RIHS01 type hashes) or ``humble`` (``TypeHashNotSupported``); also picks the rosbags typestore."""
    bridge_namespace: str = ""
    """zenoh-bridge-ros2dds ``namespace`` setting: prefixed to every key (``bridge`` mapping only)."""

    def __post_init__(self) -> None:
        if self.kind not in MAPPINGS:
            raise RosMappingError(f"kind: {self.kind!r} is not one of {list(MAPPINGS)}")
        if isinstance(self.domain_id, bool) or not isinstance(self.domain_id, int) or not 0 <= self.domain_id <= 232:
            raise RosMappingError(f"domain_id: must be an integer in 0..232, got {self.domain_id!r}")
        if self.distro not in DISTROS:
            raise RosMappingError(f"distro: {self.distro!r} is not one of {list(DISTROS)}")
        object.__setattr__(self, "namespace", normalise_ros_name(self.namespace, "namespace", True))
        object.__setattr__(self, "bridge_namespace", normalise_ros_name(self.bridge_namespace, "bridge_namespace", True))
        if self.bridge_namespace and self.kind != "bridge":
            raise RosMappingError("bridge_namespace: only applies to the bridge mapping")

    @property
    def needs_attachment(self) -> bool:
        """True under rmw_zenoh: every sample must carry the 33-byte attachment."""
        return self.kind == "rmw_zenoh"

    def ros_name(self, topic: str) -> str:
        """Fully qualified ROS topic: ``/scan`` with namespace ``/tb4`` -> ``/tb4/scan``."""
        return self.namespace + normalise_ros_name(topic, "topic", False)

    def key(self, topic: str, msgtype: str) -> str:
        """The Zenoh key of ``topic`` carrying ``msgtype`` (e.g. ``sensor_msgs/msg/LaserScan``)."""
        if msgtype not in MESSAGE_TYPES:
            dds_type_name(msgtype)  # validates the spelling; other types work if rosbags knows them
        name = self.ros_name(topic).lstrip("/")
        if self.kind == "bridge":
            return f"{self.bridge_namespace.lstrip('/')}/{name}" if self.bridge_namespace else name
        return f"{self.domain_id}/{name}/{dds_type_name(msgtype)}/{type_hash(msgtype, self.distro)}"


# -- rmw_zenoh attachment -------------------------------------------------------------
@dataclass(frozen=True)
class RmwAttachment:
    """The attachment of every rmw_zenoh sample."""

    seq: int
    timestamp_ns: int
    gid: bytes

    def to_bytes(self) -> bytes:
        if len(self.gid) != GID_SIZE:
            raise ValueError(f"gid: must be {GID_SIZE} bytes, got {len(self.gid)}")
        z = zenoh.ext.z_serialize((zenoh.ext.Int64(self.seq), zenoh.ext.Int64(self.timestamp_ns), bytes(self.gid)))
        return z.to_bytes()

    @staticmethod
    def parse(data: bytes | zenoh.ZBytes | None) -> RmwAttachment | None:
        """The attachment, or None when missing or malformed (what rmw_zenoh drops)."""
        if data is None:
            return None
        raw = data.to_bytes() if isinstance(data, zenoh.ZBytes) else bytes(data)
        if len(raw) != ATTACHMENT_SIZE:
            return None
        try:
            seq, ns, gid = zenoh.ext.z_deserialize(tuple[zenoh.ext.Int64, zenoh.ext.Int64, bytes], zenoh.ZBytes(raw))
        except (zenoh.ext.ZDeserializeError, ValueError, TypeError):
            return None
        if len(gid) != GID_SIZE:
            return None
        return RmwAttachment(int(seq), int(ns), bytes(gid))


def new_gid() -> bytes:
    """A random 16-byte publisher GID."""
    return os.urandom(GID_SIZE)


class AttachmentStamper:
    """Consecutive rmw_zenoh attachments of one publisher (sequence from 1, wall-clock ns); thread-safe."""

    def __init__(self, gid: bytes | None = None) -> None:
        self.gid = gid if gid is not None else new_gid()
        if len(self.gid) != GID_SIZE:
            raise ValueError(f"gid: must be {GID_SIZE} bytes, got {len(self.gid)}")
        self._seq = 0
        self._lock = threading.Lock()

    def next(self, timestamp_ns: int | None = None) -> bytes:
        with self._lock:
            self._seq += 1
            seq = self._seq
        return RmwAttachment(seq, time.time_ns() if timestamp_ns is None else timestamp_ns, self.gid).to_bytes()


class SequenceGaps:
    """Counts samples missed per publisher GID from rmw_zenoh sequence numbers."""

    def __init__(self) -> None:
        self._last: dict[bytes, int] = {}
        self.lost = 0

    def observe(self, att: RmwAttachment) -> int:
        last = self._last.get(att.gid)
        self._last[att.gid] = att.seq
        missed = att.seq - last - 1 if last is not None and att.seq > last + 1 else 0
        self.lost += missed
        return missed
