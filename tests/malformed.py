"""Malformed variants of a valid message: the inputs of every robustness test."""
from __future__ import annotations

import msgpack
import numpy as np

from contracts import Contract


def malformed_variants(example: Contract) -> list[bytes]:
    """Truncated, trailing bytes, wrong types, NaN, wrong schema version, deep nesting, huge length prefixes."""
    good = example.encode()
    wire = example.to_wire()
    first = next(k for k in wire if not k.startswith("_"))
    out = [good[:n] for n in (0, 1, 5, len(good) // 2, len(good) - 1)]
    out.append(good + b"\x00\x01")
    out += [
        msgpack.packb({**wire, first: [[1], 2]}),  # a type no field accepts
        msgpack.packb({**wire, first: float("nan")}),
        msgpack.packb({**wire, "_v": 99}),
        msgpack.packb({**wire, "_c": "splc.Nope"}),
        msgpack.packb({**wire, "unexpected": 1}),
        msgpack.packb({k: v for k, v in wire.items() if k != first}),
        msgpack.packb([1, 2]),
        msgpack.packb("text"),
        b"\x91" * 5000,  # nesting far deeper than any contract
        b"\xdd\xff\xff\xff\xff",  # array of 4 G elements, no data
        b"\xc6\x7f\xff\xff\xff" + b"x" * 10,  # bin of 2 GiB, no data
        b"\xc1",  # never-used msgpack byte
        np.random.default_rng(0).bytes(300),
    ]
    for k, v in wire.items():  # a NaN inside a packed float array
        if isinstance(v, dict) and set(v) == {"dtype", "shape", "data"} and v["dtype"].startswith("<f") and v["data"]:
            arr = np.frombuffer(v["data"], dtype=v["dtype"]).copy()
            arr.flat[0] = np.nan
            out.append(msgpack.packb({**wire, k: {**v, "data": arr.tobytes()}}, use_bin_type=True))
            out.append(msgpack.packb({**wire, k: {**v, "shape": [10**9]}}, use_bin_type=True))
            break
    return out
