"""The policies the evaluator can drive, by name: a trained checkpoint, or the ORCA baselines.

Each is a :class:`splc_domain.control.Policy`. Learned policies read only the
observation (what a robot has); the ORCA baselines read the full state (they
are the simulator's own behaviour policy).
"""
from __future__ import annotations

from splc_domain.control import Policy
from splc_domain.crowd import CrowdConfig, OrcaPolicy


def make_policy(spec: str, world: CrowdConfig, device: str = "cpu", safety_space: float = 0.05) -> Policy:
    """``behaviour`` (noisy ORCA, as the dataset), ``orca`` (no noise), or a checkpoint path."""
    if spec == "behaviour":
        return OrcaPolicy(world, 0.1, safety_space, "behaviour")
    if spec == "orca":
        return OrcaPolicy(world, 0.0, safety_space, "orca")
    from adapters.learning.offline_rl.policy import load_policy  # torch: only for a checkpoint

    return load_policy(spec, spec, device)
