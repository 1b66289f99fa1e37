"""The policies the evaluator can drive, by name: a trained checkpoint, or the ORCA baselines.

Each is a :class:`splc_domain.control.Policy`. Learned policies read only the
observation (what a robot has); the ORCA baselines read the full state (they
are the simulator's own behaviour policy).
"""
from __future__ import annotations

from splc_domain.control import Policy
from splc_domain.crowd import DEFAULT_PROFILE, CrowdConfig, OrcaPolicy
from splc_domain.crowd.behaviour import BEHAVIOUR_PRESETS


def make_policy(spec: str, world: CrowdConfig, device: str = "cpu", profile: str = DEFAULT_PROFILE) -> Policy:
    """``behaviour`` (noisy ORCA, the dataset's: the world ``profile``'s preset), ``orca`` (the same without noise),
    or a checkpoint path."""
    preset = BEHAVIOUR_PRESETS.get(profile, BEHAVIOUR_PRESETS[DEFAULT_PROFILE])
    if spec == "behaviour":
        return OrcaPolicy(world, preset["noise_std"], preset["safety_space"], "behaviour")
    if spec == "orca":
        return OrcaPolicy(world, 0.0, preset["safety_space"], "orca")
    from adapters.learning.offline_rl.policy import load_policy  # torch: only for a checkpoint

    return load_policy(spec, spec, device)
