"""Pure crowd-navigation world of SPLC (CrowdNav lineage), numpy + numba only.

Circle-crossing scenes with ORCA pedestrians and one robot, stepped in
batches; every episode is a pure function of its seed.
"""

from .batch import CrowdBatch, Outcome, StepResult
from .behaviour import BehaviourPolicy
from .config import (
    DEFAULT_PROFILE,
    GOAL_MODES,
    HOLONOMIC_MAX,
    KINEMATICS,
    PROFILES,
    UNICYCLE_OMEGA_MAX,
    UNICYCLE_V_MAX,
    CrowdConfig,
    get_profile,
)
from .orca import RVO_EPSILON, OrcaParams, orca_lines, orca_step
from .orca_policy import OrcaPolicy
from .seeds import (
    TEST_SEED_OFFSET,
    TEST_SEEDS,
    TEST_SIZE,
    TRAIN_EVAL_SEED_OFFSET,
    TRAIN_SEED_OFFSET,
    VAL_SEED_OFFSET,
    VAL_SEEDS,
    VAL_SIZE,
    split_seeds,
    train_eval_seed,
    train_seed,
)
from .world import CrowdWorld, WorldStep

__all__ = [
    "DEFAULT_PROFILE", "GOAL_MODES", "HOLONOMIC_MAX", "KINEMATICS", "PROFILES", "RVO_EPSILON",
    "TEST_SEED_OFFSET", "TEST_SEEDS", "TEST_SIZE", "TRAIN_EVAL_SEED_OFFSET", "TRAIN_SEED_OFFSET",
    "UNICYCLE_OMEGA_MAX", "UNICYCLE_V_MAX", "VAL_SEED_OFFSET", "VAL_SEEDS", "VAL_SIZE",
    "BehaviourPolicy", "CrowdBatch", "CrowdConfig", "CrowdWorld", "OrcaParams", "OrcaPolicy",
    "Outcome", "StepResult", "WorldStep", "get_profile", "orca_lines", "orca_step",
    "split_seeds", "train_eval_seed", "train_seed",
]
