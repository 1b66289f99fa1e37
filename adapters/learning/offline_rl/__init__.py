"""Offline RL for SPLC: IQL, CQL and TD3+BC (after CORL) with the reference's
pedestrian-attention encoder.

Importing this package does not import torch; the names below load their
module on first use.

    from adapters.learning.offline_rl import IQLConfig
    from adapters.learning.offline_rl.train import train
    agent, history = train("iql", arrays, arrays["rewards"], IQLConfig(), steps=100_000)
    action = agent.act(obs, bearing=goal_bearing(robot_xy, goal_xy))  # (2,) world frame, robot's bounds

Holonomic actions are learned in the observation's goal frame by default
(``action_frame``), so ``act`` needs the goal's bearing
(``splc_domain.control.goal_bearing``) to return a world-frame velocity.

Modules: ``config`` (settings, action bounds), ``buffer`` (replay buffer), ``agent`` (the agent
base class, action space, normaliser), ``encoders`` (ST attention / DeepSets / MLP), ``networks``
(actor, critic and value heads), ``iql``, ``cql``, ``td3bc``, ``registry`` (the algorithms by name),
``checkpoint``, ``policy`` (an agent behind the policy port), ``train`` (the loop), ``resume`` (resume points).
``train`` the function is not re-exported here: the package attribute of
that name is the submodule once it has been imported.
"""
from __future__ import annotations

from importlib import import_module
from typing import Any

_LAZY = {
    "IQL": "iql", "CQL": "cql", "TD3BC": "td3bc",
    "IQLConfig": "config", "CQLConfig": "config", "TD3BCConfig": "config", "OfflineRLConfig": "config",
    "action_bounds": "config", "Batch": "buffer", "ReplayBuffer": "buffer", "ActionSpace": "agent", "set_seed": "agent",
    "save_checkpoint": "checkpoint", "load_checkpoint": "checkpoint",
    "STEncoder": "encoders", "DeepSetsEncoder": "encoders", "MLPEncoder": "encoders", "make_encoder": "encoders",
    "make_agent": "registry", "make_config": "registry", "make_buffer": "registry",
    "AgentPolicy": "policy", "load_policy": "policy",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(import_module(f"{__name__}.{_LAZY[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
