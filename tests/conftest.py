"""Shared fixtures. Every bus in the tests is on loopback: explicit tcp/127.0.0.1
endpoints on free ports, multicast scouting off (the BusConfig default)."""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable, Iterator

import pytest

if os.environ.get("PYTEST_XDIST_WORKER") and not os.environ.get("OMP_NUM_THREADS"):
    # Two test workers share the cores: a worker and everything it starts (trainers, simulators) take one
    # thread each. Two 2-thread OpenMP pools on 2 cores spin against each other: a 20 s training test
    # took 207 s beside the cluster tests. Set before torch is imported anywhere in this process.
    os.environ["OMP_NUM_THREADS"] = "1"

from adapters.bus import Bus, BusConfig, free_hub_port

REPO = Path(__file__).resolve().parents[1]


def free_port() -> int:
    """A free loopback port for an endpoint a test names (a hub, a ROS router, a web server), below the ephemeral
    range (``free_hub_port``): with two test workers, the other's peers listen on ephemeral ports all the time."""
    return free_hub_port()


@pytest.fixture(autouse=True)
def torch_threads(request: pytest.FixtureRequest) -> Iterator[None]:
    """``pytest.mark.torch_threads(n)``: torch uses at most n threads in the test. Tiny models run fastest
    on one thread, and a shared 2-core machine stays responsive; torch is not imported otherwise."""
    marker = request.node.get_closest_marker("torch_threads")
    if marker is None:
        yield
        return
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(min(int(marker.args[0]), before))
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="session", autouse=True)
def private_hub() -> Iterator[str]:
    """Profiles the tests launch (``splc collect``, jobs, ``splc up``) meet on a hub of this session's own,
    not on the default tcp/127.0.0.1:7447, where a user's pipeline may be running: every ``splc`` and service
    process the tests start inherits ``SPLC_HUB``, which their entry points read."""
    hub = f"tcp/127.0.0.1:{free_hub_port()}"  # not an ephemeral port: another test's peers could take it between jobs
    previous = os.environ.get("SPLC_HUB")
    os.environ["SPLC_HUB"] = hub
    yield hub
    if previous is None:
        os.environ.pop("SPLC_HUB", None)
    else:
        os.environ["SPLC_HUB"] = previous


@pytest.fixture
def bus_config() -> BusConfig:
    """An embedded-mesh config with its own hub port, so tests never meet each other."""
    return BusConfig(hub=f"tcp/127.0.0.1:{free_hub_port()}")


@pytest.fixture
def open_bus(bus_config: BusConfig) -> Iterator[Callable[[], Bus]]:
    opened: list[Bus] = []

    def make() -> Bus:
        bus = Bus.open(bus_config)
        opened.append(bus)
        return bus

    yield make
    for b in opened:
        b.close()


def service_env(cfg: BusConfig) -> dict[str, str]:
    """The environment of a child process on ``cfg``'s embedded mesh: its entry point takes the hub from SPLC_HUB."""
    assert cfg == BusConfig(hub=cfg.hub), "only an embedded-mesh bus travels in SPLC_HUB; give other buses as flags"
    return {**os.environ, "SPLC_HUB": cfg.hub, "PYTHONUNBUFFERED": "1", "PYTHONPATH": str(REPO)}


def start_service(module: str, cfg: BusConfig, *args: str, **kw: object) -> subprocess.Popen[bytes]:
    return subprocess.Popen([sys.executable, "-m", f"services.{module}", *args], env=service_env(cfg),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, cwd=kw.get("cwd", REPO))  # type: ignore[arg-type]


def wait_for(predicate: Callable[[], bool], timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(0.02)


def wait_healthy(bus: Bus, name: str, timeout_s: float = 30.0) -> None:
    from contracts import keys

    wait_for(lambda: keys.health(name) in bus.tokens(keys.HEALTH_ALL, 0.5), timeout_s, f"{name} health token")
