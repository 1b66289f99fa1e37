"""On-robot control, pure (numpy only): the policy's observation from live states,
policy action -> base twist, and the safety governor in front of the base.

* :func:`observation_for_policy`: odometry + pedestrians -> the simulator's
  78-feature observation (6 pedestrians; fewer or more by a documented rule).
* :func:`action_to_twist`: holonomic or unicycle action -> base-frame twist
  (heading controller on a differential drive), scaled to the robot's speed.
* :func:`goal_to_world` / :func:`world_to_goal`: a holonomic action in the
  observation's goal frame or the world frame (see :mod:`.action_frame`).
* :class:`SafetyGovernor`: watchdog, NaN/Inf rejection, speed and
  acceleration limits, stop radius, latched stop; see :mod:`.governor`.
* :class:`Policy`: the policy port (:class:`PolicyInput` in, one action per
  robot out); :class:`GoalPolicy`, the built-in goal heuristic, implements it.
"""
from splc_domain.control.action_frame import ACTION_FRAMES, goal_bearing, goal_to_world, world_to_goal
from splc_domain.control.governor import (
    NON_FINITE,
    NOT_CHECKED,
    ODOMETRY_TIMEOUT,
    OK,
    PERCEPTION_TIMEOUT,
    POLICY_TIMEOUT,
    REASONS,
    STOP_COMMAND,
    STOP_RADIUS,
    STOP_REASONS,
    ZERO,
    GovernorConfig,
    SafetyGovernor,
    StopEvent,
    Twist,
    braking,
)
from splc_domain.control.goal_policy import GoalPolicy
from splc_domain.control.observation import (
    FEATURES,
    PED_RADIUS_FEATURE,
    TRAINING_GOAL_BEARING,
    observation_for_policy,
    present_rows,
    rotate_xy,
    select_pedestrians,
    training_frame_rotation,
)
from splc_domain.control.policy import EpisodeKeys, Policy, PolicyInput
from splc_domain.control.safety import nearest_clearance
from splc_domain.control.twist import (
    BASES,
    DIFF_DRIVE,
    HOLONOMIC,
    HOLONOMIC_MAX,
    KINEMATICS,
    UNICYCLE,
    UNICYCLE_OMEGA_MAX,
    UNICYCLE_V_MAX,
    action_to_twist,
    clip_to_policy_box,
    goal_action,
    wrap_angle,
)

__all__ = [
    "ACTION_FRAMES", "goal_bearing", "goal_to_world", "world_to_goal",
    "BASES", "DIFF_DRIVE", "FEATURES", "HOLONOMIC", "HOLONOMIC_MAX", "KINEMATICS", "NON_FINITE", "NOT_CHECKED",
    "ODOMETRY_TIMEOUT", "OK", "PED_RADIUS_FEATURE", "PERCEPTION_TIMEOUT", "POLICY_TIMEOUT", "REASONS", "STOP_COMMAND", "STOP_RADIUS",
    "STOP_REASONS", "TRAINING_GOAL_BEARING", "UNICYCLE", "UNICYCLE_OMEGA_MAX", "UNICYCLE_V_MAX", "ZERO",
    "EpisodeKeys", "GoalPolicy", "GovernorConfig", "Policy", "PolicyInput", "SafetyGovernor", "StopEvent", "Twist", "action_to_twist", "braking", "clip_to_policy_box",
    "goal_action", "nearest_clearance", "observation_for_policy", "present_rows", "rotate_xy", "select_pedestrians",
    "training_frame_rotation", "wrap_angle",
]
