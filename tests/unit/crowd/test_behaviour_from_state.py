"""A behaviour policy in another process, seeing only state messages, acts exactly as in-process."""
from __future__ import annotations

import numpy as np
import pytest

from splc_domain.crowd import BehaviourPolicy, CrowdBatch, get_profile
from splc_domain.crowd.behaviour import EpisodeNoise, behaviour_from_state

pytestmark = pytest.mark.unit


@pytest.mark.parametrize("profile", ["reference", "paper"])
def test_state_only_policy_matches_in_process_policy(profile: str) -> None:
    cfg = get_profile(profile)
    batch = CrowdBatch(cfg, [2000, 2001, 2002, 2003])
    local, remote, noise = BehaviourPolicy(cfg), BehaviourPolicy(cfg), EpisodeNoise(0.1)
    episode = np.arange(4)
    for _ in range(250):  # several episodes per world, noise blocks refilled
        a = local.act(batch)
        b = behaviour_from_state(remote, noise, batch.robot_position, batch.robot_velocity, batch.robot_theta,
                                 batch.robot_goal, batch.ped_positions, batch.ped_velocities, episode, batch.seeds,
                                 batch.reset_draws, batch.step_index)
        assert np.array_equal(a, b)
        done = batch.step(a).done
        for w in np.flatnonzero(done):
            episode[w] = episode.max() + 1
            batch.reset(int(w), 2000 + int(episode[w]))
