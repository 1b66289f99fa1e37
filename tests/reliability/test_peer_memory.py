"""Issue 15, point 5: memory does not grow with every new peer.

With Zenoh's shared memory on (its default), each new local peer that sent a few messages of 100 KB or more
left about 19 MB in every subscriber, never returned: 11 such peers cost a subscriber 215 MB. The project's
sessions turn shared memory off (``adapters.bus.config``); then the same 11 peers cost 8 MB.
"""
from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

from adapters.bus import Bus, BusConfig
from contracts import Qos
from services.bench.faults_bench import rss_mb
from tests.conftest import REPO, service_env

pytestmark = pytest.mark.reliability

SUBSCRIBER = """
import sys, time
from adapters.bus import Bus
from adapters.bus.config import bus_config_from_environ
import os
bus = Bus.open(bus_config_from_environ(os.environ))
bus.subscribe_raw("splc/peers/**", lambda raw: None, max_bytes=1 << 30)
print("ready", flush=True)
while True:
    time.sleep(1)
"""


def test_new_peers_sending_large_messages_leave_no_memory_behind(bus_config: BusConfig) -> None:
    sub = subprocess.Popen([sys.executable, "-c", SUBSCRIBER], env=service_env(bus_config), cwd=REPO,
                           stdout=subprocess.PIPE, text=True)
    try:
        assert sub.stdout is not None and sub.stdout.readline().strip() == "ready"
        rss: list[float] = []
        for _peer in range(6):  # each a new Zenoh session: a new peer of the mesh
            with Bus.open(bus_config) as peer:
                pub = peer.raw_publisher("splc/peers/x", Qos.LOSSLESS)
                assert pub.wait_for_subscribers(10)
                for _ in range(5):
                    pub.put_bytes(os.urandom(1_000_000))
                time.sleep(0.3)
            time.sleep(0.3)
            rss.append(rss_mb(sub.pid))
        growth = [round(r - rss[0], 1) for r in rss]
        print(f"subscriber RSS after each new peer, MB above the first: {growth}")
        assert rss[-1] - rss[0] < 10.0, growth  # with shared memory on: about 19 MB per peer, 96 MB here
    finally:
        sub.kill()
        sub.wait()
