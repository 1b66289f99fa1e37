"""Recordings (the project's MCAP, msgpack messages) to an MCAP file in Foxglove's schemas.

The same channels as the live view (:class:`adapters.foxglove.scene.FoxgloveScene`), written by the
Foxglove SDK's MCAP writer at each message's recorded log time. Robot-path recordings (odometry, scan,
pedestrians, goal, actions, commands) and the lockstep simulator's batched ones (``TransitionBatch``:
every world's scene on ``/worlds/scene``; ``EpisodeEvent``: ``/episodes``) both export; ``episodes``
keeps only those episodes of a lockstep recording.
"""
from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import foxglove

from adapters.foxglove.scene import FoxgloveScene
from splc_domain.crowd import CrowdConfig
from adapters.recording import iter_contracts
from contracts import ContractError, EpisodeEvent, TransitionBatch


def export_foxglove(inputs: Iterable[str | Path], out: str | Path, episodes: set[int] | None = None,
                    robot_radius: float = CrowdConfig().robot_radius) -> dict[str, Any]:
    """Writes ``out`` (which must not exist) and says how many messages went to each topic and which were skipped."""
    ctx = foxglove.Context()
    scene = FoxgloveScene(ctx, robot_radius)
    shown: Counter[str] = Counter()
    skipped: Counter[str] = Counter()
    errors: list[ContractError] = []
    writer = foxglove.open_mcap(str(out), context=ctx)
    try:
        for rec, msg in iter_contracts(inputs, errors=errors):
            if isinstance(msg, TransitionBatch):
                if not scene.log_worlds(msg, rec.log_time_ns, episodes):
                    continue
            elif isinstance(msg, EpisodeEvent) and episodes is not None and msg.episode not in episodes:
                continue
            elif not scene.log(msg, rec.log_time_ns):
                skipped[type(msg).NAME] += 1
                continue
            shown[type(msg).NAME] += 1
    finally:
        writer.close()
    return {"out": str(out), "messages": dict(shown), "skipped": dict(skipped), "undecodable": len(errors),
            "topics": scene.topics()}
