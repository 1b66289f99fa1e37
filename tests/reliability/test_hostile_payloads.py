"""Hostile payloads, stamps and files (issue 15, points 2, 3, 4 and 7), as an adversarial test sent them.

Every decode failure is a ContractError (counted as malformed, never a handler error); what an error
quotes of a message is short; sequence stamps are untrusted; a flipped byte in a recording is an
error naming the chunk, never a wrong value.
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import msgpack
import pytest

from adapters.bus.stamps import MAX_PLAUSIBLE_GAP, GapCounter, Stamp
from contracts import REGISTRY, ContractError, Odometry, ServiceStatus, StopCommand
from contracts._base import MAX_QUOTED_CHARS
from tests.conftest import REPO

pytestmark = pytest.mark.reliability


def nested(depth: int) -> bytes:
    """A list nested ``depth`` deep, as msgpack bytes (msgpack's own packer refuses to make it)."""
    return b"\x91" * depth + b"\x01"


def message(fields: dict[str, object], raw: dict[str, bytes]) -> bytes:
    """A msgpack map of ``fields`` (packed) and ``raw`` (already msgpack bytes)."""
    n = len(fields) + len(raw)
    head = bytes([0x80 | n]) if n < 16 else b"\xde" + n.to_bytes(2, "big")
    return head + b"".join(msgpack.packb(k) + msgpack.packb(v) for k, v in fields.items()) + \
        b"".join(msgpack.packb(k) + v for k, v in raw.items())


HOSTILE = {
    "deep list": nested(10_000),
    "deep list in a field": message({"_c": "splc.StopCommand", "_v": 1, "stamp_ns": 1, "stop": True}, {"reason": nested(5000)}),
    "50 MB name": msgpack.packb({"_c": "x" * 5_000_000, "_v": 1}),
    "huge key": msgpack.packb({"_c": "splc.StopCommand", "_v": 1, "k" * 1_000_000: 1}),
    "array of the wrong shape": msgpack.packb({"_c": "splc.Odometry", "_v": 1, "stamp_ns": 1, "frame_id": "o", "x": [1, [2]],
                                                "y": 0.0, "yaw": 0.0, "vx": 0.0, "vy": 0.0, "wz": 0.0}),
    "integer beyond 64 bits in a float field": msgpack.packb({"_c": "splc.StopCommand", "_v": 1, "stamp_ns": -1, "stop": True}),
    "not msgpack": b"\xc1\xc1\xc1",
}


@pytest.mark.parametrize("name", sorted(HOSTILE))
@pytest.mark.parametrize("contract", [StopCommand, Odometry, ServiceStatus])
def test_every_decode_failure_is_a_contract_error_with_a_short_message(contract: type, name: str) -> None:
    with pytest.raises(ContractError) as info:
        contract.decode(HOSTILE[name])
    assert len(str(info.value)) <= 3 * MAX_QUOTED_CHARS + 10


def test_every_registered_contract_turns_deep_nesting_into_a_contract_error() -> None:
    deep = nested(20_000)
    for name, cls in REGISTRY.items():
        payload = message({"_c": name, "_v": cls.VERSION}, {f.name: deep for f in cls._FIELDS})
        with pytest.raises(ContractError):
            cls.decode(payload)


def test_crafted_sequence_stamps_are_invalid_not_losses() -> None:
    g = GapCounter()
    pub = b"p" * 16
    assert g.observe(Stamp(pub, 0, 0)) == 0
    assert g.observe(Stamp(pub, 2**64 - 1, 0)) == 0  # a jump no real publisher makes
    assert (g.gaps, g.invalid) == (0, 1)
    assert g.observe(Stamp(pub, 5, 0)) == 0 and g.late == 1  # and the old numbers are behind it now: late, not lost
    assert (g.gaps, g.invalid) == (0, 1)
    other = b"q" * 16
    g.observe(Stamp(other, 10, 0))
    assert g.observe(Stamp(other, 11 + MAX_PLAUSIBLE_GAP + 1, 0)) == 0 and g.invalid == 2
    assert g.observe(Stamp(other, 11 + MAX_PLAUSIBLE_GAP + 5, 0)) == 3 and g.gaps == 3  # real losses still count
    status = ServiceStatus(service="s", kind="k", state="ready", pid=1, uptime_s=1.0, received=g.seen, published=0,
                           dropped=0, lost=g.gaps, detail={"invalid_stamps": float(g.invalid)}, message="")
    assert ServiceStatus.decode(status.encode()).lost == 3  # the status reply still encodes


def _recording(path: Path, compression: str) -> int:
    """A recording of 500 odometry messages in small chunks; returns the offset of its second chunk."""
    from mcap.reader import make_reader

    from adapters.recording import McapFile

    mcap = McapFile(path, compression=compression, chunk_size=4096)
    for i in range(500):
        payload = Odometry(stamp_ns=i, frame_id="odom", x=float(i), y=0.0, yaw=0.0, vx=0.0, vy=0.0, wz=0.0).encode()
        mcap.write(mcap.channel("splc/sim0/odom", "test", payload), i, i, i, payload)
    mcap.close()
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    chunk = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)[1]
    data = bytearray(path.read_bytes())
    middle = chunk.chunk_start_offset + chunk.chunk_length // 2
    for k in range(64):
        data[middle + k] ^= 0xFF
    path.write_bytes(bytes(data))
    return int(chunk.chunk_start_offset)


@pytest.mark.parametrize("compression", ["zstd", "none"])
def test_flipped_bytes_in_a_chunk_are_an_error_naming_its_offset(tmp_path: Path, compression: str) -> None:
    from adapters.recording import iter_contracts
    from adapters.recording.reader import RecordingDamaged

    bad = tmp_path / "flipped.mcap"
    offset = _recording(bad, compression)
    with pytest.raises(RecordingDamaged, match=f"byte offset {offset} "):
        for _ in iter_contracts([bad]):
            pass
    res = subprocess.run([sys.executable, "-m", "services.cli.main", "export", "foxglove", str(bad), "-o", str(tmp_path / "out.mcap")],
                         capture_output=True, text=True, cwd=tmp_path, env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"})
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1 and f"offset {offset}" in res.stderr, res.stderr
    assert not (tmp_path / "out.mcap").exists()  # no half-written output either
