"""The algorithms by name: their configs, agents and replay buffers."""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from adapters.learning.offline_rl.agent import OfflineAgent
from adapters.learning.offline_rl.buffer import ReplayBuffer, dataset_actions
from adapters.learning.offline_rl.config import CONFIGS, OfflineRLConfig
from adapters.learning.offline_rl.cql import CQL
from adapters.learning.offline_rl.iql import IQL
from adapters.learning.offline_rl.td3bc import TD3BC


def agent_classes() -> dict[str, type[OfflineAgent]]:
    """algo name -> agent class."""
    return {"iql": IQL, "cql": CQL, "td3bc": TD3BC}


def make_config(algo: str, **overrides: Any) -> OfflineRLConfig:
    """The algorithm's default config with ``overrides`` applied (unknown names raise TypeError)."""
    if algo not in CONFIGS:
        raise ValueError(f"unknown algorithm {algo!r}; one of {sorted(CONFIGS)}")
    return CONFIGS[algo](**overrides)


def make_agent(algo: str, cfg: OfflineRLConfig | None = None) -> OfflineAgent:
    classes = agent_classes()
    if algo not in classes:
        raise ValueError(f"unknown algorithm {algo!r}; one of {sorted(classes)}")
    return classes[algo](cfg if cfg is not None else make_config(algo))


def make_buffer(arrays: Mapping[str, np.ndarray], rewards: np.ndarray, cfg: OfflineRLConfig) -> ReplayBuffer:
    # The buffer's stream is seeded apart from the agent's generator (seed + 1) and the init (seed).
    # Actions enter in the frame the agent learns in (see OfflineRLConfig.action_frame).
    arrays = {**arrays, "actions": dataset_actions(arrays, cfg)}
    return ReplayBuffer(arrays, rewards, seed=cfg.seed + 2, device=cfg.device,
                        timeouts_as_terminal=cfg.timeouts_as_terminal)
