"""The contract base: immutable messages with msgpack encoding and strict decoding.

Wire format (pinned by golden fixtures in ``tests/data/contracts``): one msgpack
map with the reserved keys ``_c`` (contract name) and ``_v`` (schema version)
followed by the fields in declaration order. Arrays travel as a map
``{"dtype": "<f4", "shape": [..], "data": <bin>}``; nested contracts as maps
without the reserved keys. Changing any of this requires a schema version bump.
"""
from __future__ import annotations

import dataclasses
import math
import reprlib
import types
import typing
from typing import Any, ClassVar, TypeVar, Union, get_args, get_origin, get_type_hints

import msgpack
import numpy as np

from contracts._fields import Arr, F, Qos
from contracts.errors import SplcError

T = TypeVar("T", bound="Contract")

# Bounds for untrusted input: a message may never be larger than this.
MAX_PAYLOAD_BYTES = 256 * 1024 * 1024
MAX_DEPTH = 32
MAX_QUOTED_CHARS = 200
"""An error quotes at most this much of a message (a field name, a value): log lines stay short whatever arrives."""

_quote = reprlib.Repr()  # keyword arguments only from Python 3.12: set the limits one by one
_quote.maxlevel, _quote.maxstring, _quote.maxother = 3, 80, 80
_quote.maxlist = _quote.maxdict = _quote.maxtuple = _quote.maxset = 6


def quoted(value: Any) -> str:
    """A short, bounded repr of untrusted input (deep nesting and long strings are cut, never recursed into)."""
    try:
        text = _quote.repr(value)
    except Exception:  # a repr that fails (or recurses) on hostile input
        text = f"<{type(value).__name__}>"
    return _short(text)


def _short(text: str) -> str:
    return text if len(text) <= MAX_QUOTED_CHARS else text[: MAX_QUOTED_CHARS - 3] + "..."


class ContractError(SplcError, ValueError):
    """Raised for any message that does not match its contract; names the field."""

    def __init__(self, contract: str, field: str, reason: str) -> None:
        contract, field, reason = _short(str(contract)), _short(str(field)), _short(str(reason))
        super().__init__(f"{contract}.{field}: {reason}")
        self.contract = contract
        self.field = field
        self.reason = reason


@dataclasses.dataclass(frozen=True)
class _FieldInfo:
    name: str
    kind: str  # int float bool str bytes array contract contracts dict strs
    spec: F | Arr
    optional: bool
    target: Any = None  # nested contract class, or dict value type


class Contract:
    """Base of every message. Subclasses are created with :func:`contract`."""

    NAME: ClassVar[str]
    VERSION: ClassVar[int]
    STREAM: ClassVar[str]
    QOS: ClassVar[Qos]
    MAX_BYTES: ClassVar[int]
    """Largest encoded size a subscriber accepts (see :func:`contract`)."""
    _FIELDS: ClassVar[tuple[_FieldInfo, ...]]

    # -- construction-time validation -------------------------------------------------
    def __post_init__(self) -> None:
        for info in self._FIELDS:
            value = getattr(self, info.name)
            object.__setattr__(self, info.name, _check(self.NAME, info, value))

    # -- wire -------------------------------------------------------------------------
    def to_wire(self) -> dict[str, Any]:
        """The msgpack-ready map of this message, including the reserved header keys."""
        out: dict[str, Any] = {"_c": self.NAME, "_v": self.VERSION}
        out.update(self._body())
        return out

    def _body(self) -> dict[str, Any]:
        return {info.name: _to_wire(info, getattr(self, info.name)) for info in self._FIELDS}

    def encode(self) -> bytes:
        return msgpack.packb(self.to_wire(), use_bin_type=True)

    @classmethod
    def decode(cls: type[T], data: bytes | bytearray | memoryview) -> T:
        """Decode and validate ``data``; any defect raises :class:`ContractError`."""
        if len(data) > MAX_PAYLOAD_BYTES:
            raise ContractError(cls.NAME, "<payload>", f"{len(data)} bytes exceeds the limit")
        if not data or data[0] not in _MAP_HEADERS:  # refused before anything is unpacked: junk costs no objects
            raise ContractError(cls.NAME, "<payload>", "not a msgpack map")
        try:
            raw = msgpack.unpackb(bytes(data), raw=False, strict_map_key=True, use_list=True,
                                  max_array_len=MAX_WIRE_ARRAY_LEN, max_map_len=MAX_WIRE_MAP_LEN)
        except Exception as exc:  # msgpack raises several unrelated types
            raise ContractError(cls.NAME, "<payload>", f"not a msgpack message ({type(exc).__name__}: {exc})") from None
        try:
            return cls.from_wire(raw)
        except ContractError:
            raise
        except (RecursionError, ValueError, TypeError, KeyError, IndexError, OverflowError, AttributeError) as exc:
            # odd shapes and deep nesting: malformed input, whatever part of the checks noticed it
            raise ContractError(cls.NAME, "<payload>", f"malformed ({type(exc).__name__}: {exc})") from None

    @classmethod
    def from_wire(cls: type[T], raw: Any) -> T:
        if not isinstance(raw, dict):
            raise ContractError(cls.NAME, "<payload>", f"expected a map, got {type(raw).__name__}")
        name, version = raw.get("_c"), raw.get("_v")
        if name != cls.NAME:
            raise ContractError(cls.NAME, "_c", f"message is {quoted(name)}")
        if version != cls.VERSION:
            raise ContractError(cls.NAME, "_v", f"schema version {quoted(version)}, expected {cls.VERSION}")
        body = {k: v for k, v in raw.items() if k not in ("_c", "_v")}
        return cls._from_body(body, depth=0)

    @classmethod
    def _from_body(cls: type[T], body: Any, depth: int) -> T:
        if depth > MAX_DEPTH:
            raise ContractError(cls.NAME, "<payload>", "nesting too deep")
        if not isinstance(body, dict):
            raise ContractError(cls.NAME, "<payload>", f"expected a map, got {type(body).__name__}")
        known = {info.name for info in cls._FIELDS}
        extra = [k for k in body if k not in known]
        if extra:
            raise ContractError(cls.NAME, str(extra[0]), "unknown field")
        kwargs: dict[str, Any] = {}
        for info in cls._FIELDS:
            if info.name in body:
                kwargs[info.name] = _from_wire(cls.NAME, info, body[info.name], depth)
            elif not _has_default(cls, info.name):
                raise ContractError(cls.NAME, info.name, "missing")
        try:
            return cls(**kwargs)
        except ContractError:
            raise
        except (TypeError, ValueError) as exc:
            raise ContractError(cls.NAME, "<payload>", str(exc)) from None

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        return all(_equal(getattr(self, f.name), getattr(other, f.name)) for f in self._FIELDS)

    __hash__ = None  # type: ignore[assignment]  # arrays make messages unhashable


def _equal(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.dtype == b.dtype and np.array_equal(a, b)
    return bool(a == b)


def _has_default(cls: type, name: str) -> bool:
    f = cls.__dataclass_fields__[name]  # type: ignore[attr-defined]
    return f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING


# ---------------------------------------------------------------------------------------
# Field introspection


_SCALARS = {int: "int", float: "float", bool: "bool", str: "str", bytes: "bytes"}


def _field_infos(cls: type) -> tuple[_FieldInfo, ...]:
    hints = get_type_hints(cls, include_extras=True)
    infos = []
    for f in dataclasses.fields(cls):
        hint = hints[f.name]
        if get_origin(hint) is not typing.Annotated:
            raise TypeError(f"{cls.__name__}.{f.name}: annotate with Annotated[T, F(...)] or Arr(...)")
        base, *meta = get_args(hint)
        spec = next((m for m in meta if isinstance(m, (F, Arr))), None)
        if spec is None:
            raise TypeError(f"{cls.__name__}.{f.name}: missing F/Arr spec")
        optional = False
        if get_origin(base) in (Union, types.UnionType) and type(None) in get_args(base):
            optional = True
            base = next(a for a in get_args(base) if a is not type(None))
        infos.append(_classify(cls, f.name, base, spec, optional))
    return tuple(infos)


def _classify(cls: type, name: str, base: Any, spec: F | Arr, optional: bool) -> _FieldInfo:
    if isinstance(spec, Arr):
        return _FieldInfo(name, "array", spec, optional)
    if base in _SCALARS:
        return _FieldInfo(name, _SCALARS[base], spec, optional)
    if isinstance(base, type) and issubclass(base, Contract):
        return _FieldInfo(name, "contract", spec, optional, base)
    origin, args = get_origin(base), get_args(base)
    if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
        item = args[0]
        if isinstance(item, type) and issubclass(item, Contract):
            return _FieldInfo(name, "contracts", spec, optional, item)
        if item is str:
            return _FieldInfo(name, "strs", spec, optional)
        if item is float:
            return _FieldInfo(name, "floats", spec, optional)
    if origin is dict and args[0] is str and args[1] in (int, float, str):
        return _FieldInfo(name, "dict", spec, optional, args[1])
    raise TypeError(f"{cls.__name__}.{name}: unsupported field type {base!r}")


# ---------------------------------------------------------------------------------------
# Validation (runs on construction, hence on decode too)


def _check(contract: str, info: _FieldInfo, value: Any) -> Any:
    if value is None:
        if info.optional:
            return None
        raise ContractError(contract, info.name, "must not be null")
    kind, spec = info.kind, info.spec
    if kind == "array":
        return _check_array(contract, info.name, spec, value)  # type: ignore[arg-type]
    if kind == "bool":
        if not isinstance(value, (bool, np.bool_)):
            raise ContractError(contract, info.name, f"expected bool, got {type(value).__name__}")
        return bool(value)
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise ContractError(contract, info.name, f"expected int, got {type(value).__name__}")
        return _check_range(contract, info.name, spec, int(value))
    if kind == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise ContractError(contract, info.name, f"expected float, got {type(value).__name__}")
        value = float(value)
        if not math.isfinite(value):
            raise ContractError(contract, info.name, f"not finite: {value}")
        return _check_range(contract, info.name, spec, value)
    if kind == "str":
        if not isinstance(value, str):
            raise ContractError(contract, info.name, f"expected str, got {type(value).__name__}")
        choices = getattr(spec, "choices", None)
        if choices is not None and value not in choices:
            raise ContractError(contract, info.name, f"{quoted(value)} not one of {list(choices)}")
        return value
    if kind == "bytes":
        if not isinstance(value, (bytes, bytearray, memoryview)):
            raise ContractError(contract, info.name, f"expected bytes, got {type(value).__name__}")
        return bytes(value)
    if kind == "contract":
        if not isinstance(value, info.target):
            raise ContractError(contract, info.name, f"expected {info.target.__name__}")
        return value
    if kind == "contracts":
        items = tuple(value) if isinstance(value, (list, tuple)) else None
        if items is None or not all(isinstance(v, info.target) for v in items):
            raise ContractError(contract, info.name, f"expected a sequence of {info.target.__name__}")
        return items
    if kind == "strs":
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
            raise ContractError(contract, info.name, "expected a sequence of str")
        return tuple(value)
    if kind == "floats":
        if not isinstance(value, (list, tuple)):
            raise ContractError(contract, info.name, "expected a sequence of float")
        out = []
        for v in value:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
                raise ContractError(contract, info.name, f"bad element {quoted(v)}")
            out.append(float(v))
        return tuple(out)
    if kind == "dict":
        return _check_dict(contract, info, value)
    raise AssertionError(kind)


def _check_dict(contract: str, info: _FieldInfo, value: Any) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ContractError(contract, info.name, f"expected a map, got {type(value).__name__}")
    out: dict[str, Any] = {}
    for k, v in value.items():
        if not isinstance(k, str):
            raise ContractError(contract, info.name, f"key {quoted(k)} is not a string")
        if info.target is str:
            ok = isinstance(v, str)
        elif info.target is int:
            ok = isinstance(v, int) and not isinstance(v, bool)
        else:
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(float(v))
            v = float(v) if ok else v
        if not ok:
            raise ContractError(contract, f"{info.name}[{k}]", f"expected {info.target.__name__}, got {quoted(v)}")
        out[k] = v
    return out


def _check_range(contract: str, name: str, spec: F | Arr, value: float) -> Any:
    if spec.ge is not None and value < spec.ge:
        raise ContractError(contract, name, f"{value} < minimum {spec.ge}")
    if spec.le is not None and value > spec.le:
        raise ContractError(contract, name, f"{value} > maximum {spec.le}")
    return value


def _check_array(contract: str, name: str, spec: Arr, value: Any) -> np.ndarray:
    dtype = np.dtype(spec.dtype).newbyteorder("<")
    try:
        arr = np.asarray(value)
    except Exception:
        raise ContractError(contract, name, "not array-like") from None
    if arr.dtype != dtype:
        if arr.dtype.kind not in "biuf" or (arr.dtype.kind == "f" and dtype.kind in "iu"):
            raise ContractError(contract, name, f"dtype {arr.dtype}, expected {dtype}")
        arr = arr.astype(dtype)
    if arr.ndim != len(spec.shape) or any(s is not None and s != n for s, n in zip(spec.shape, arr.shape)):
        raise ContractError(contract, name, f"shape {arr.shape}, expected {_shape_text(spec.shape)}")
    if dtype.kind == "f" and arr.size:
        if spec.finite and not np.isfinite(arr).all():
            raise ContractError(contract, name, "contains NaN or Inf")
        if not spec.finite and np.isnan(arr).any():
            raise ContractError(contract, name, "contains NaN")
    if arr.size and spec.ge is not None and arr.min() < spec.ge:
        raise ContractError(contract, name, f"value {arr.min()} < minimum {spec.ge}")
    if arr.size and spec.le is not None and arr.max() > spec.le:
        raise ContractError(contract, name, f"value {arr.max()} > maximum {spec.le}")
    if arr.flags.writeable:  # a caller's array: copy so the message stays immutable
        arr = np.ascontiguousarray(arr).copy()
        arr.flags.writeable = False
    return arr


def _shape_text(shape: tuple[int | None, ...]) -> str:
    return "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"


# ---------------------------------------------------------------------------------------
# Wire conversion


def _to_wire(info: _FieldInfo, value: Any) -> Any:
    if value is None:
        return None
    if info.kind == "array":
        arr: np.ndarray = value
        return {"dtype": arr.dtype.str, "shape": list(arr.shape), "data": arr.tobytes()}
    if info.kind == "contract":
        return value._body()
    if info.kind == "contracts":
        return [v._body() for v in value]
    if info.kind in ("strs", "floats"):
        return list(value)
    return value


def _from_wire(contract: str, info: _FieldInfo, raw: Any, depth: int) -> Any:
    if raw is None:
        return None
    if info.kind == "array":
        return _array_from_wire(contract, info.name, info.spec, raw)  # type: ignore[arg-type]
    if info.kind == "contract":
        return info.target._from_body(raw, depth + 1)
    if info.kind == "contracts":
        if not isinstance(raw, list):
            raise ContractError(contract, info.name, "expected a list")
        return tuple(info.target._from_body(item, depth + 1) for item in raw)
    return raw


def _array_from_wire(contract: str, name: str, spec: Arr, raw: Any) -> np.ndarray:
    if not isinstance(raw, dict) or set(raw) != {"dtype", "shape", "data"}:
        raise ContractError(contract, name, "array must be a map of dtype, shape, data")
    dtype_text, shape, data = raw["dtype"], raw["shape"], raw["data"]
    expected = np.dtype(spec.dtype).newbyteorder("<")
    if dtype_text != expected.str:
        raise ContractError(contract, name, f"dtype {quoted(dtype_text)}, expected {expected.str!r}")
    if not isinstance(shape, list) or not all(isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in shape):
        raise ContractError(contract, name, f"bad shape {quoted(shape)}")
    if not isinstance(data, bytes):
        raise ContractError(contract, name, "data must be bytes")
    count = math.prod(shape)
    if count * expected.itemsize != len(data):
        raise ContractError(contract, name, f"{len(data)} bytes for shape {shape} of {expected.str}")
    arr = np.frombuffer(data, dtype=expected).reshape(shape)
    return _check_array(contract, name, spec, arr)


# ---------------------------------------------------------------------------------------
# Declaration


REGISTRY: dict[str, type[Contract]] = {}


_MAP_HEADERS = frozenset([*range(0x80, 0x90), 0xDE, 0xDF])
"""The first byte of a msgpack map (fixmap, map 16, map 32): every message is one."""
MAX_WIRE_ARRAY_LEN = 4096
"""Longest list a message holds on the wire (arrays travel as bytes; lists are shapes): junk that claims a longer
one is refused before a million Python objects are made of it (and kept in the heap's high-water mark)."""
MAX_WIRE_MAP_LEN = 65536
"""Most entries of a map on the wire (a status reply's detail is the largest: a few thousand keys)."""

MAX_BYTES = 16 * 1024 * 1024
"""A message's encoded size limit unless its contract sets a smaller one (the largest, a TransitionBatch of
64 worlds, is a few hundred KiB)."""


def contract(name: str, version: int, stream: str, qos: Qos, max_bytes: int = MAX_BYTES) -> typing.Callable[[type[T]], type[T]]:
    """Class decorator: turn an annotated class into a frozen, registered contract. ``max_bytes``: the largest
    encoded message a subscriber takes; a larger payload is counted and dropped before it is copied or decoded
    (a flood of 50 MB payloads on a control key must not stall the loop that reads it)."""
    if max_bytes < 1:
        raise TypeError(f"contract {name!r}: max_bytes must be positive")

    def wrap(cls: type[T]) -> type[T]:
        if name in REGISTRY:
            raise TypeError(f"contract {name!r} declared twice")
        dc = dataclasses.dataclass(frozen=True, kw_only=True, eq=False)(cls)
        dc.NAME, dc.VERSION, dc.STREAM, dc.QOS, dc.MAX_BYTES = name, version, stream, qos, max_bytes
        dc._FIELDS = _field_infos(dc)
        REGISTRY[name] = dc
        return dc

    return wrap


def peek_header(raw: Any) -> tuple[str, int] | None:
    """The (name, version) of an already unpacked message, or None if it has no header."""
    if isinstance(raw, dict) and isinstance(raw.get("_c"), str) and isinstance(raw.get("_v"), int):
        return raw["_c"], raw["_v"]
    return None
