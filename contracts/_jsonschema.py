"""JSON Schema (draft 2020-12) generated from a contract, used for MCAP schema records."""
from __future__ import annotations

from typing import Any

from contracts._base import Contract, _FieldInfo
from contracts._fields import Arr, F

_JSON_TYPES = {"int": "integer", "float": "number", "bool": "boolean", "str": "string"}


def json_schema(cls: type[Contract]) -> dict[str, Any]:
    """The schema of ``cls``'s wire map, including the reserved header keys."""
    schema = _object_schema(cls)
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = cls.NAME
    schema["description"] = (cls.__doc__ or "").strip()
    schema["properties"] = {
        "_c": {"const": cls.NAME, "description": "contract name"},
        "_v": {"const": cls.VERSION, "description": "schema version"},
        **schema["properties"],
    }
    schema["required"] = ["_c", "_v", *schema["required"]]
    schema["x-qos"] = cls.QOS.value
    return schema


def _object_schema(cls: type[Contract]) -> dict[str, Any]:
    props = {info.name: _field_schema(info) for info in cls._FIELDS}
    required = [i.name for i in cls._FIELDS if not _defaulted(cls, i.name)]
    return {"type": "object", "properties": props, "required": required, "additionalProperties": False}


def _defaulted(cls: type, name: str) -> bool:
    import dataclasses

    f = cls.__dataclass_fields__[name]  # type: ignore[attr-defined]
    return f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING


def _field_schema(info: _FieldInfo) -> dict[str, Any]:
    spec = info.spec
    out: dict[str, Any]
    if isinstance(spec, Arr):
        out = {
            "type": "object",
            "description": "packed little-endian array",
            "properties": {
                "dtype": {"const": _le(spec.dtype)},
                "shape": {
                    "type": "array",
                    "items": {"type": "integer", "minimum": 0},
                    "prefixItems": [{"const": s} if s is not None else {"type": "integer"} for s in spec.shape],
                    "minItems": len(spec.shape),
                    "maxItems": len(spec.shape),
                },
                "data": {"type": "string", "contentEncoding": "binary", "description": "msgpack bin"},
            },
            "required": ["dtype", "shape", "data"],
            "x-finite": spec.finite,
        }
    elif info.kind in _JSON_TYPES:
        out = {"type": _JSON_TYPES[info.kind]}
        if spec.ge is not None:
            out["minimum"] = spec.ge
        if spec.le is not None:
            out["maximum"] = spec.le
        if isinstance(spec, F) and spec.choices:
            out["enum"] = list(spec.choices)
    elif info.kind == "bytes":
        out = {"type": "string", "contentEncoding": "binary", "description": "msgpack bin"}
    elif info.kind == "contract":
        out = _object_schema(info.target)
    elif info.kind == "contracts":
        out = {"type": "array", "items": _object_schema(info.target)}
    elif info.kind == "strs":
        out = {"type": "array", "items": {"type": "string"}}
    elif info.kind == "floats":
        out = {"type": "array", "items": {"type": "number"}}
    else:  # dict
        out = {"type": "object", "additionalProperties": {"type": _JSON_TYPES[{int: "int", float: "float", str: "str"}[info.target]]}}
    if spec.doc:
        out["description"] = spec.doc
    if spec.unit:
        out["x-unit"] = spec.unit
    if info.optional:
        out = {"anyOf": [out, {"type": "null"}]}
    return out


def _le(dtype: str) -> str:
    import numpy as np

    return np.dtype(dtype).newbyteorder("<").str
