"""Golden fixtures pin the wire format: a change needs a schema version bump.

Regenerate fixtures for a *new* version with ``python -m tests.unit.test_golden``;
existing fixture files are never rewritten.
"""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

from contracts import REGISTRY
from tests.unit.contract_examples import EXAMPLES

pytestmark = pytest.mark.unit
GOLDEN = Path(__file__).resolve().parents[1] / "data" / "contracts"


def fixture_path(name: str) -> Path:
    cls = REGISTRY[name]
    return GOLDEN / f"{name}.v{cls.VERSION}.msgpack"


@pytest.mark.parametrize("name", sorted(EXAMPLES))
def test_encoding_matches_golden_fixture(name: str) -> None:
    path = fixture_path(name)
    assert path.exists(), f"no golden fixture for {name} v{REGISTRY[name].VERSION}: run python -m tests.unit.test_golden"
    example = EXAMPLES[name]()
    assert example.encode() == path.read_bytes(), f"{name} wire format changed without a version bump"
    assert type(example).decode(path.read_bytes()) == example


def main() -> int:
    GOLDEN.mkdir(parents=True, exist_ok=True)
    for name in sorted(EXAMPLES):
        path = fixture_path(name)
        if path.exists():
            continue
        path.write_bytes(EXAMPLES[name]().encode())
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
