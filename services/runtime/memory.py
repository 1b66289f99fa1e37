"""The C allocator's settings for the long-running services that receive bursts of large payloads.

glibc raises its mmap threshold to the largest block freed so far; after that, freed 1 MB buffers (a Zenoh
reassembly, a copied scan, a fuzzer's flood) stay in the heap for good. Fixed at its initial 128 KiB, such a
buffer is mapped on its own and unmapped when freed. ``splc bench faults``, three fuzzing peers with payloads of
up to 1 MB, two runs each: RSS growth per service 9.1-15.5 MB at glibc's default, 2.3-10.4 MB fixed. The setting
must be in the environment when the process starts (a later ``mallopt`` measured worse for the leg tracker:
21 MB), so the launcher and the benches pass it to the services named here. Simulation and training, which
allocate large arrays every step, keep the default: mapping each of them would cost time.
"""
from __future__ import annotations

from collections.abc import Mapping

MMAP_THRESHOLD_BYTES = 128 * 1024
ARENAS = 2
"""glibc's arenas for such a process: by default one per thread up to 8 per core, each keeping its own high-water
mark of Zenoh's receive buffers. Three more runs of the same fuzzing, the leg tracker (the service whose handler
holds the interpreter longest): 9.7, 18.9, 18.7 MB with the threshold alone, 6.2, 6.5, 9.8 MB with 2 arenas."""
RETURNS_LARGE_BUFFERS = frozenset({"actuation", "policy", "leg_tracker", "robot", "recorder"})
"""Service modules started with the fixed threshold."""


def service_environment(module: str, environ: Mapping[str, str]) -> dict[str, str]:
    """``environ`` for a process of ``module``, with the allocator setting where the module takes it."""
    env = dict(environ)
    if module in RETURNS_LARGE_BUFFERS:
        env.setdefault("MALLOC_MMAP_THRESHOLD_", str(MMAP_THRESHOLD_BYTES))
        env.setdefault("MALLOC_ARENA_MAX", str(ARENAS))
    return env
