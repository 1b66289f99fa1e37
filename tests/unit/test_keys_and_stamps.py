"""Key scheme and per-publisher sequence gap counting."""
from __future__ import annotations

import pytest

from adapters.bus.stamps import GapCounter, Stamp, Stamper, pack_stamp, parse_stamp
from contracts import keys

pytestmark = pytest.mark.unit


def test_key_scheme() -> None:
    assert keys.stream("sim0", "odom") == "splc/sim0/odom"
    assert keys.stream("sim0", "peds/truth") == "splc/sim0/peds/truth"
    assert keys.health("recorder") == "splc/health/recorder"
    assert keys.service_of_health_key("splc/health/recorder") == "recorder"
    assert keys.artifact_data("a" * 64) == "splc/artifacts/data/" + "a" * 64
    for bad in ("", "a/b", "*", "x y"):
        with pytest.raises(ValueError):
            keys.health(bad)
    with pytest.raises(ValueError):
        keys.artifact_data("xyz")


def test_stamps_round_trip_and_increase() -> None:
    st = Stamper()
    a, b = parse_stamp(st.next()), parse_stamp(st.next())
    assert a is not None and b is not None and (a.seq, b.seq) == (0, 1) and a.publisher == b.publisher
    assert parse_stamp(pack_stamp(a)) == a
    assert parse_stamp(b"short") is None and parse_stamp(None) is None


def test_gap_counter_counts_per_publisher() -> None:
    g = GapCounter()
    for seq in (0, 1, 4, 5):
        g.observe(Stamp(b"a" * 16, seq, 0))
    for seq in (10, 12):
        g.observe(Stamp(b"b" * 16, seq, 0))
    g.observe(Stamp(b"a" * 16, 3, 0))
    assert (g.gaps, g.late, g.seen) == (3, 1, 7)
    strict = GapCounter(expect_from_zero=True)
    strict.observe(Stamp(b"c" * 16, 2, 0))
    assert strict.gaps == 2
