"""Learned rewards: preference-trained reward models and dataset relabelling.

    reward_models    PreferenceTransformer (SPLC), MLPReward (HPR/RPR), Ensemble     [torch]
    reward_training  RewardTrainConfig, train_reward, save/load_reward_model          [torch]
    relabel          relabel (sliding / episode windows), normalisation               [torch]
    synthetic        synthetic queries and datasets for benchmarks and tests        [numpy]

The numpy-only parts (queries, metrics, windows, normalisation, minibatch streams) are in
``splc_domain.learning``; ``PreferenceQueries`` and ``reward_auc`` are re-exported here.

Importing this package does not import torch: the torch-backed names below are resolved
lazily on first attribute access, so light consumers (CLI help, contracts, dashboards)
stay fast and torch-free.
"""
from __future__ import annotations

import importlib
from typing import Any

from splc_domain.learning.metrics import reward_auc
from splc_domain.learning.queries import PreferenceQueries

_LAZY = {
    "PreferenceTransformer": "reward_models", "MLPReward": "reward_models", "Ensemble": "reward_models",
    "RewardTrainConfig": "reward_training", "train_reward": "reward_training",
    "evaluate_reward": "reward_training", "save_reward_model": "reward_training",
    "load_reward_model": "reward_training",
}
# ``relabel`` is deliberately not re-exported: the name is also the submodule's, and a
# package attribute that is sometimes the function and sometimes the module is a trap.
# Use ``from adapters.learning.relabel import relabel``.

__all__ = ["PreferenceQueries", "reward_auc", *_LAZY]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value
