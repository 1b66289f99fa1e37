"""Contracts: round trips, strict validation naming the field, immutability, schemas."""
from __future__ import annotations

import dataclasses
from typing import Annotated

import msgpack
import numpy as np
import pytest

from contracts import REGISTRY, Arr, Contract, ContractError, F, Qos, contract, json_schema
from tests.unit.contract_examples import EXAMPLES

pytestmark = pytest.mark.unit


@contract("splc.test.Sample", version=3, stream="sample", qos=Qos.LATEST)
class Sample(Contract):
    """A contract used only by these tests."""

    stamp_ns: Annotated[int, F(unit="ns", ge=0)]
    speed: Annotated[float, F(unit="m/s", ge=0, le=2)]
    mode: Annotated[str, F(choices=("a", "b"))]
    ranges: Annotated[np.ndarray, Arr("float32", (None,), unit="m")]
    pose: Annotated[np.ndarray, Arr("float64", (3,))]
    note: Annotated[str | None, F()] = None


def good(**kw: object) -> Sample:
    base = dict(stamp_ns=5, speed=1.5, mode="a", ranges=np.arange(4, dtype=np.float32), pose=np.zeros(3))
    base.update(kw)
    return Sample(**base)  # type: ignore[arg-type]


def raw(**kw: object) -> bytes:
    wire = good().to_wire()
    wire.update(kw)
    return msgpack.packb(wire, use_bin_type=True)


def test_round_trip_preserves_every_field() -> None:
    msg = good(note="hi")
    back = Sample.decode(msg.encode())
    assert back == msg and back.note == "hi" and back.ranges.dtype == np.float32


def test_arrays_travel_as_packed_bytes() -> None:
    wire = msgpack.unpackb(good().encode(), raw=False)
    assert wire["ranges"] == {"dtype": "<f4", "shape": [4], "data": np.arange(4, dtype="<f4").tobytes()}
    assert wire["_c"] == "splc.test.Sample" and wire["_v"] == 3


def test_messages_are_immutable() -> None:
    msg = good()
    with pytest.raises(dataclasses.FrozenInstanceError):
        msg.speed = 0.1  # type: ignore[misc]
    with pytest.raises(ValueError):
        msg.ranges[0] = 9.0
    source = np.ones(3)
    m2 = good(pose=source)
    source[0] = 7
    assert m2.pose[0] == 1.0


@pytest.mark.parametrize(
    "payload, field",
    [
        (lambda: raw(speed="fast"), "speed"),
        (lambda: raw(speed=float("nan")), "speed"),
        (lambda: raw(speed=3.0), "speed"),
        (lambda: raw(stamp_ns=-1), "stamp_ns"),
        (lambda: raw(mode="c"), "mode"),
        (lambda: raw(extra=1), "extra"),
        (lambda: raw(_v=2), "_v"),
        (lambda: raw(_c="splc.Other"), "_c"),
        (lambda: raw(pose={"dtype": "<f8", "shape": [2], "data": b"\0" * 16}), "pose"),
        (lambda: raw(pose={"dtype": "<f4", "shape": [3], "data": b"\0" * 12}), "pose"),
        (lambda: raw(pose={"dtype": "<f8", "shape": [3], "data": b"\0" * 7}), "pose"),
        (lambda: raw(pose={"dtype": "<f8", "shape": [3], "data": np.array([0, np.inf, 0]).tobytes()}), "pose"),
        (lambda: raw(ranges=[1.0, 2.0]), "ranges"),
        (lambda: good().encode()[:-2], "<payload>"),
        (lambda: good().encode() + b"\x00", "<payload>"),
        (lambda: b"\x91" * 100_000, "<payload>"),
        (lambda: b"\xdb\xff\xff\xff\xf0abc", "<payload>"),
        (lambda: msgpack.packb([1, 2, 3]), "<payload>"),
        (lambda: b"", "<payload>"),
    ],
)
def test_bad_payloads_raise_contract_error_naming_the_field(payload, field) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ContractError) as info:
        Sample.decode(payload())
    assert info.value.field == field and info.value.contract == "splc.test.Sample"
    assert str(info.value).startswith(f"splc.test.Sample.{field}:")


def test_missing_field_is_named() -> None:
    wire = good().to_wire()
    del wire["speed"]
    with pytest.raises(ContractError, match=r"\.speed: missing"):
        Sample.decode(msgpack.packb(wire))


def test_construction_validates_too() -> None:
    with pytest.raises(ContractError, match="speed"):
        good(speed=-1.0)
    with pytest.raises(ContractError, match="pose"):
        good(pose=np.zeros(4))


def test_json_schema_describes_fields_units_and_header() -> None:
    schema = json_schema(Sample)
    props = schema["properties"]
    assert props["_c"] == {"const": "splc.test.Sample", "description": "contract name"}
    assert props["speed"]["x-unit"] == "m/s" and props["speed"]["maximum"] == 2
    assert props["pose"]["properties"]["dtype"] == {"const": "<f8"}
    assert set(schema["required"]) == {"_c", "_v", "stamp_ns", "speed", "mode", "ranges", "pose"}
    assert schema["x-qos"] == "latest"


def test_every_registered_contract_has_an_example_and_a_schema() -> None:
    names = {n for n in REGISTRY if not n.startswith("splc.test.")}
    assert names <= set(EXAMPLES), f"add examples for {sorted(names - set(EXAMPLES))}"
    for name in names:
        json_schema(REGISTRY[name])
        ex = EXAMPLES[name]()
        assert type(ex).decode(ex.encode()) == ex


def test_declaring_a_name_twice_fails() -> None:
    with pytest.raises(TypeError, match="declared twice"):
        @contract("splc.test.Sample", version=1, stream="x", qos=Qos.LATEST)
        class Again(Contract):
            a: Annotated[int, F()]
