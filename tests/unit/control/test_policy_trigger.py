"""The policy loop with ``tick_on_perception``: a new pedestrian message is acted on at once; the timer still runs."""
from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from contracts import keys
from tests.unit.control.test_policy_service import feed_all, goal, odom, peds, service

pytestmark = pytest.mark.unit
ACTION = keys.stream("sim0", "policy/action")


def _run(svc: object) -> threading.Thread:
    t = threading.Thread(target=svc.run, daemon=True)  # type: ignore[attr-defined]
    t.start()
    return t


def _wait(pred: object, timeout_s: float = 2.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not pred():  # type: ignore[operator]
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.001)


@pytest.mark.parametrize("on_perception", [True, False])
def test_a_pedestrian_message_triggers_a_tick_only_when_asked(on_perception: bool) -> None:
    svc, bus = service(rate_hz=1.0, tick_on_perception=on_perception, max_input_age_s=5.0)
    feed_all(bus, odom(), goal(), peds(np.array([[3.0, 0.0]])))
    thread = _run(svc)
    try:
        sent = bus.pubs[ACTION].sent
        _wait(lambda: len(sent) == 1)  # the first timer tick, at once
        ticks = svc.perception_ticks  # the inputs fed before the loop started may have woken the first tick
        p = peds(np.array([[2.0, 0.0]]))
        t = time.monotonic()
        bus.feed(keys.stream("sim0", "peds/truth"), p)
        if on_perception:
            _wait(lambda: len(sent) == 2)
            assert time.monotonic() - t < 0.1 and sent[-1].perception_stamp_ns == p.stamp_ns
            assert svc.perception_ticks == ticks + 1
            time.sleep(0.5)
            assert len(sent) == 2  # the 1 s period restarted from the perception tick
            _wait(lambda: len(sent) == 3, 1.0)  # ... and still ticks on its own
        else:
            time.sleep(0.3)
            assert len(sent) == 1 and svc.perception_ticks == ticks == 0
    finally:
        svc.stopping.set()
        thread.join(timeout=2)
    assert not thread.is_alive()
