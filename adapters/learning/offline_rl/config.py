"""The three algorithms' settings (defaults: the reference IQL and CORL) and the robot's action bounds."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from adapters.learning.offline_rl.encoders import ENCODERS
from splc_domain.control.action_frame import ACTION_FRAMES
from splc_domain.crowd.config import DEFAULT_PROFILE, PROFILES, get_profile

Kinematics = Literal["holonomic", "unicycle"]


@dataclass
class OfflineRLConfig:
    """Settings every algorithm shares. Defaults: the reference IQL / CORL."""

    # -- problem --
    obs_dim: int = 78                      # 6 pedestrians x 13 features
    action_dim: int = 2
    kinematics: Kinematics = "holonomic"   # holonomic (vx, vy) in [-1,1]^2; unicycle v in [0,1], omega in [-1,1]
    world_profile: str = DEFAULT_PROFILE   # the training world (splc_domain.crowd.PROFILES): its robot's action box
    #                                        when it has these kinematics (a TurtleBot 4's 0.306 m/s, 1.9 rad/s), and
    #                                        the radii and speed the robot path puts in the policy's observation
    action_frame: Literal["world", "goal"] = "goal"  # holonomic: learn (vx, vy) in the observation's goal frame
    #                                        (rotated back on acting; splc_domain.control.action_frame) or, as the
    #                                        reference, in the world frame. Unicycle (v, omega) is frame-free.
    # -- networks --
    encoder: Literal["attention", "deepsets", "mlp"] = "attention"  # reference ST encoder, per-pedestrian
    #                                        MLP + mean (DeepSets), or CORL's plain MLP on the raw state
    num_peds: int = 6                      # attention encoder: rows of the observation
    ped_features: int = 13                 # attention encoder: features per row
    enc_width: int = 128                   # attention encoder: token width
    enc_heads: int = 4
    enc_ffn: int = 512                     # attention encoder: feed-forward inner width
    set_width: int = 128                   # deepsets encoder: per-pedestrian MLP width
    set_layers: int = 2                    # deepsets encoder: per-pedestrian MLP layers
    mlp_enc_layers: int = 0                # mlp encoder: trunk layers before the heads; 0 = identity (CORL MLPs exactly)
    mlp_enc_hidden: int = 256
    hidden: int = 256                      # head width
    shared_critic_encoder: bool = True     # twin Q heads on one encoder (reference IQL) or one encoder each
    critic_layer_norm: bool = False        # LayerNorm after each hidden layer of the Q heads (ReBRAC's critics;
    #                                        networks.QHead); off: CORL's plain MLP heads
    # -- learning --
    gamma: float = 0.99
    tau: float = 0.005                     # Polyak rate of target networks
    batch_size: int = 256
    max_steps: int = 100_000               # length of the run; the cosine schedules span it
    reward_scale: float = 1.0              # r <- r*scale + bias inside update (CORL's modify_reward knobs)
    reward_bias: float = 0.0
    # -- data --
    normalize_obs: bool = False            # z-score observations per feature (CORL default on; the reference uses none;
    #                                        agent.ObsNormalizer)
    obs_std_eps: float = 1e-3              # added to the std, as CORL
    timeouts_as_terminal: bool = True      # reference: done = terminals, timeouts included
    perception: Literal["truth", "tracker"] = "truth"  # what the policy reads in training: the observations as
    #                                        recorded, or as the robot's leg tracker gives them (rows dropped by
    #                                        distance as it misses them, track noise; offline_rl.augment)
    privileged_critic: bool = False        # perception tracker: only the actor reads the tracker's view, the critics
    #                                        (training only) the true states; False: every network reads that view
    sensor_degradation: float = 0.0        # perception tracker: each sample's LiDAR drawn between the default (0) and
    #                                        this share of the way to the degraded one measured (1; offline_rl.augment)
    track_noise_scale: float = 1.0         # perception tracker: multiplies the measured track errors (offline_rl.augment)
    # -- runtime --
    seed: int = 0
    device: str = "cpu"
    fused_adam: bool = True                # one fused Adam kernel per optimizer (same maths, fewer launches)

    def __post_init__(self) -> None:
        if self.kinematics not in ("holonomic", "unicycle"):
            raise ValueError(f"kinematics must be holonomic or unicycle, got {self.kinematics!r}")
        if self.encoder not in ENCODERS:
            raise ValueError(f"encoder must be one of {ENCODERS}, got {self.encoder!r}")
        if self.action_frame not in ACTION_FRAMES:
            raise ValueError(f"action_frame must be one of {ACTION_FRAMES}, got {self.action_frame!r}")
        if self.perception not in ("truth", "tracker"):
            raise ValueError(f"perception must be truth or tracker, got {self.perception!r}")
        if not 0.0 <= self.sensor_degradation <= 1.0:
            raise ValueError(f"sensor_degradation must be in [0, 1], got {self.sensor_degradation}")
        if not 0.0 <= self.track_noise_scale <= 10.0:
            raise ValueError(f"track_noise_scale must be in [0, 10], got {self.track_noise_scale}")
        if self.action_dim != 2:
            raise ValueError("both kinematics have 2-dimensional actions")
        if self.world_profile not in PROFILES:
            raise ValueError(f"world_profile must be one of {sorted(PROFILES)}, got {self.world_profile!r}")

    @property
    def goal_frame(self) -> bool:
        """Whether actions are learned in the goal frame (holonomic only: (v, omega) needs no rotation)."""
        return self.action_frame == "goal" and self.kinematics == "holonomic"


@dataclass
class IQLConfig(OfflineRLConfig):
    """Implicit Q-Learning (CORL iql.py / reference crowd_nav/offline/iql.py)."""

    expectile: float = 0.7                 # CORL iql_tau: V regresses to this expectile of Q_target
    beta: float = 3.0                      # inverse temperature of the advantage weights
    exp_adv_max: float = 100.0             # clip of exp(beta * A)
    actor_lr: float = 3e-4
    qf_lr: float = 3e-4
    vf_lr: float = 3e-4
    actor_cosine: bool = True              # CosineAnnealingLR(actor, T_max=max_steps)
    hidden_layers: int = 2
    log_std_min: float = -20.0
    log_std_max: float = 2.0
    one_backward: bool = True              # one backward pass over the three losses' sum (same gradients as
    #                                        CORL's three passes, ~1.2x the steps/s on 2 cores); False: three


@dataclass
class CQLConfig(OfflineRLConfig):
    """Conservative Q-Learning on SAC (CORL cql.py TrainConfig)."""

    shared_critic_encoder: bool = False    # CORL has two independent critics
    policy_lr: float = 3e-5
    qf_lr: float = 3e-4
    alpha_multiplier: float = 1.0
    use_automatic_entropy_tuning: bool = True  # SAC alpha, its Adam at policy_lr as CORL
    target_entropy: float | None = None    # None: -action_dim
    backup_entropy: bool = False
    target_update_period: int = 1
    cql_n_actions: int = 10
    cql_importance_sample: bool = True
    cql_lagrange: bool = False
    cql_target_action_gap: float = -1.0
    cql_temp: float = 1.0
    cql_alpha: float = 10.0                # CORL TrainConfig and MuJoCo yaml value (ContinuousCQL's own default is 5)
    cql_max_target_backup: bool = False
    cql_clip_diff_min: float = -math.inf
    cql_clip_diff_max: float = math.inf
    orthogonal_init: bool = True           # critic heads (encoders keep their own init)
    q_hidden_layers: int = 3
    actor_hidden_layers: int = 3
    bc_steps: int = 0                      # first steps with a behaviour-cloning actor loss
    log_std_multiplier: float = 1.0
    log_std_offset: float = -1.0
    # reward_scale/bias stay 1/0 (inherited): CORL's dataclass declares them twice so its
    # effective defaults are the AntMaze 5/-1; the MuJoCo yaml sets 1/0.


@dataclass
class TD3BCConfig(OfflineRLConfig):
    """TD3+BC (CORL td3_bc.py)."""

    shared_critic_encoder: bool = False    # CORL has two independent critics
    alpha: float = 2.5                     # lambda = alpha / mean|Q(s, pi(s))|
    policy_noise: float = 0.2              # target smoothing noise, in units of the half-range (CORL: x max_action)
    noise_clip: float = 0.5
    policy_freq: int = 2
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    hidden_layers: int = 2


CONFIGS: dict[str, type[OfflineRLConfig]] = {"iql": IQLConfig, "cql": CQLConfig, "td3bc": TD3BCConfig}


def action_bounds(kinematics: Kinematics, world_profile: str = DEFAULT_PROFILE) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) per action dimension: the world profile's own robot box when its robot has ``kinematics``,
    else the reference and paper worlds' box for them."""
    if kinematics not in ("holonomic", "unicycle"):
        raise ValueError(f"unknown kinematics {kinematics!r}")
    world = get_profile(world_profile)
    if world.kinematics != kinematics:
        world = get_profile("reference" if kinematics == "holonomic" else "paper")
    return np.array(world.action_low, np.float32), np.array(world.action_high, np.float32)
