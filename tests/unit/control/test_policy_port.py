"""The policy port: every policy takes a PolicyInput batch and returns one action per row, unchanged from
the code it replaced (the goal heuristic, ORCA with and without noise, a trained agent)."""
from __future__ import annotations

import math
import types

import numpy as np
import pytest

from adapters.learning.offline_rl.config import IQLConfig
from adapters.learning.offline_rl.policy import AgentPolicy
from adapters.learning.offline_rl.registry import make_agent
from services.policy.policies import live_input
from splc_domain.control import EpisodeKeys, GoalPolicy, Policy, PolicyInput, goal_action, goal_bearing, observation_for_policy
from splc_domain.crowd import BehaviourPolicy, CrowdBatch, OrcaPolicy, get_profile

pytestmark = pytest.mark.unit
WORLD = get_profile("reference")


def batch_input(batch: CrowdBatch, episode: np.ndarray) -> PolicyInput:
    return PolicyInput(obs=batch.observe(), robot_pos=batch.robot_position, robot_vel=batch.robot_velocity,
                       robot_theta=batch.robot_theta, robot_goal=batch.robot_goal, ped_pos=batch.ped_positions,
                       ped_vel=batch.ped_velocities,
                       episodes=EpisodeKeys(episode, batch.seeds, batch.reset_draws, batch.step_index))


def tiny_agent(kinematics: str = "holonomic") -> AgentPolicy:
    return AgentPolicy(make_agent("iql", IQLConfig(kinematics=kinematics, hidden=32, enc_width=32, enc_ffn=64)), "tiny")


@pytest.mark.parametrize("make", [GoalPolicy, lambda: GoalPolicy("unicycle"), lambda: OrcaPolicy(WORLD),
                                  lambda: OrcaPolicy(WORLD, 0.0, name="orca"), tiny_agent],
                         ids=["goal", "goal-unicycle", "behaviour", "orca", "checkpoint"])
def test_each_policy_implements_the_port(make: object) -> None:
    policy = make()  # type: ignore[operator]
    assert isinstance(policy, Policy)
    assert policy.kinematics in ("holonomic", "unicycle") and isinstance(policy.name, str) and policy.obs_dim in (0, 78)
    batch = CrowdBatch(WORLD, [1000, 1001, 1002])
    a = policy.act(batch_input(batch, np.arange(3)))
    assert a.shape == (3, 2) and a.dtype == np.float64 and np.isfinite(a).all()


def test_the_goal_heuristic_is_goal_action_row_by_row() -> None:
    rng = np.random.default_rng(0)
    pos, goal, theta = rng.normal(size=(5, 2)), rng.normal(size=(5, 2)) * 3, rng.uniform(-3, 3, 5)
    goal[0] = pos[0]  # at the goal: zero
    x = PolicyInput(obs=np.zeros((5, 0), np.float32), robot_pos=pos, robot_vel=np.zeros((5, 2)), robot_theta=theta,
                    robot_goal=goal, ped_pos=np.zeros((5, 0, 2)), ped_vel=np.zeros((5, 0, 2)))
    for kin in ("holonomic", "unicycle"):
        got = GoalPolicy(kin, 0.7).act(x)
        want = np.array([goal_action(pos[i], float(theta[i]), goal[i], kin, 0.7) for i in range(5)])
        assert np.array_equal(got, want) and (got[0] == 0).all()


@pytest.mark.parametrize("noise", [0.1, 0.0])
def test_orca_behind_the_port_acts_as_the_in_process_behaviour_policy(noise: float) -> None:
    batch = CrowdBatch(WORLD, [2000, 2001, 2002])
    local, port = BehaviourPolicy(WORLD, noise), OrcaPolicy(WORLD, noise)
    episode = np.arange(3)
    for _ in range(120):  # past an episode end per world: streams restart on reset
        a = local.act(batch)
        assert np.array_equal(port.act(batch_input(batch, episode)), a)
        done = batch.step(a).done
        for w in np.flatnonzero(done):
            episode[w] = episode.max() + 1
            batch.reset(int(w), 2000 + int(episode[w]))


def test_orca_needs_the_episodes_it_continues() -> None:
    x = batch_input(CrowdBatch(WORLD, [2000]), np.zeros(1, np.int64))
    with pytest.raises(ValueError, match="episodes"):
        OrcaPolicy(WORLD).act(PolicyInput(x.obs, x.robot_pos, x.robot_vel, x.robot_theta, x.robot_goal, x.ped_pos, x.ped_vel))


def test_a_checkpoint_acts_on_observation_and_bearing() -> None:
    policy = tiny_agent()
    assert policy.obs_dim == 78 and policy.num_peds == 6 and policy.kinematics == "holonomic"
    x = batch_input(CrowdBatch(WORLD, [1000, 1001]), np.arange(2))
    assert np.array_equal(x.bearing, goal_bearing(x.robot_pos, x.robot_goal))
    want = policy.agent.act(x.obs, deterministic=True, bearing=x.bearing)
    assert np.array_equal(policy.act(x), want.astype(np.float64))
    stub = types.SimpleNamespace(cfg=types.SimpleNamespace(kinematics="holonomic", obs_dim=77))
    with pytest.raises(ValueError, match="13 features"):
        AgentPolicy(stub, "odd")  # type: ignore[arg-type]


def test_live_input_builds_the_observation_only_for_a_policy_that_reads_one() -> None:
    robot, vel, goal = np.array([0.0, -4.0]), np.array([0.0, 0.3]), np.array([0.0, 4.0])
    peds, ped_vel = np.array([[1.0, 0.0], [2.0, 1.0]]), np.zeros((2, 2))
    g = live_input(GoalPolicy(), robot, vel, math.pi / 2, goal, peds, ped_vel)
    assert g.obs.shape == (1, 0) and g.ped_pos.shape == (1, 2, 2) and g.episodes is None and g.bearing[0] == math.pi / 2
    agent = tiny_agent("unicycle")
    x = live_input(agent, robot, vel, math.pi / 2, goal, peds, ped_vel, robot_radius=0.25, pad_distance=7.0)
    want = observation_for_policy(robot, vel, math.pi / 2, goal, peds, ped_vel, "unicycle", num_peds=6, radius=0.25, ped_radius=0.3,
                                  pad_distance=7.0)
    assert np.array_equal(x.obs, want[None]) and x.obs.dtype == np.float32
