"""The replayed tracker view of a dataset equals the view the tracker had in the loop (``splc perceive``)."""
from __future__ import annotations

import logging

import numpy as np
import pytest

from adapters.dataset_store import rows_of
from adapters.sim.lidar import LidarConfig
from contracts import ActionBatch, TransitionBatch, WorldsState
from services.evaluator.perception import TrackedPerception
from services.perceive.replay import replay_tracker_observations
from services.sim.lockstep import LockstepRunner
from splc_domain.crowd import get_profile
from splc_domain.dataset import order_and_cut
from splc_domain.episodes import EpisodeScheduler
from tests.unit.sim.test_lockstep_perception import _Never, _Streams

pytestmark = pytest.mark.unit


def _collect(world_name: str, episodes: int, slots: int) -> tuple[dict[str, np.ndarray], dict[tuple[int, int], np.ndarray]]:
    """A lockstep collection with LiDAR (a noisy go-to-goal robot): its dataset rows, and the tracker's
    observation of every state as the evaluator's perception made it in the loop, by (episode, step)."""
    world = get_profile(world_name)
    perception = TrackedPerception(world, world.num_peds)
    in_loop: dict[tuple[int, int], np.ndarray] = {}
    rng = np.random.default_rng(7)

    def answer(s: WorldsState) -> ActionBatch:
        obs = perception.observe(s)
        for i in range(len(s.slots)):
            in_loop[(int(s.episode[i]), int(s.step[i]))] = obs[i]
        to_goal = s.robot_goal - s.robot_pos
        heading = np.arctan2(to_goal[:, 1], to_goal[:, 0]) + rng.normal(0.0, 0.6, len(s.slots))
        if world.kinematics == "holonomic":
            act = 0.8 * np.column_stack([np.cos(heading), np.sin(heading)])
        else:
            act = np.column_stack([np.full(len(s.slots), 0.25), np.clip(heading - s.robot_theta, -1.0, 1.0)])
        return ActionBatch(tick=s.tick, stamp_ns=0, slots=s.slots, actions=act, source="test")

    streams = _Streams(answer)
    runner = LockstepRunner(streams, world, slots, EpisodeScheduler("train", None, episodes), logging.getLogger("test"),  # type: ignore[arg-type]
                            lidar=LidarConfig())
    runner.start_all()
    while runner.step(_Never()):
        pass
    batches = [m for m in streams.trans_pub.sent if isinstance(m, TransitionBatch)]
    parts = [rows_of(m) for m in batches]
    arrays = order_and_cut({k: np.concatenate([p[k] for p in parts]) for k in parts[0]}, None)
    return arrays, in_loop


@pytest.mark.parametrize("world_name", ["reference", "turtlebot4"])
def test_the_replayed_tracker_view_is_the_one_the_tracker_had_in_the_loop(world_name: str) -> None:
    world = get_profile(world_name)
    arrays, in_loop = _collect(world_name, episodes=5, slots=3)
    seed_of = EpisodeScheduler("train").seed_of
    r = replay_tracker_observations(world, arrays, seed_of, LidarConfig(), worlds=2)  # other slots than the collection's
    assert r.outcome_differs == 0 and r.max_obs_error.max() < 1e-4  # the replayed states are the recorded ones
    expected = np.stack([in_loop[(int(e), int(t))] for e, t in zip(arrays["episode"], arrays["step"])])
    assert np.abs(r.observations - expected).max() < 1e-3  # the same scans, tracked the same way
    assert not np.allclose(r.observations, arrays["observations"])  # and not the truth: misses, noise, confirmation
    # the next observation is the next state's, within an episode
    same = arrays["episode"][1:] == arrays["episode"][:-1]
    assert np.array_equal(r.next_observations[:-1][same], r.observations[1:][same])
    assert r.metrics["replay_rows"] == len(arrays["episode"]) and 0.5 < r.metrics["tracking_recall_3m"] <= 1.0


def test_true_tracks_give_back_the_recorded_observations() -> None:
    world = get_profile("reference")
    arrays, _ = _collect("reference", episodes=4, slots=2)
    r = replay_tracker_observations(world, arrays, EpisodeScheduler("train").seed_of, LidarConfig(), source="true-tracks")
    assert np.abs(r.observations - arrays["observations"]).max() < 1e-4
    assert np.abs(r.next_observations - arrays["next_observations"]).max() < 1e-4


def test_a_part_of_the_episodes_fills_only_its_rows() -> None:
    world = get_profile("reference")
    arrays, _ = _collect("reference", episodes=4, slots=2)
    r = replay_tracker_observations(world, arrays, EpisodeScheduler("train").seed_of, LidarConfig(), episodes=[1, 2])
    mine = np.isin(arrays["episode"], [1, 2])
    assert np.abs(r.observations[mine]).sum() > 0 and not r.observations[~mine].any()
    assert r.metrics["replay_rows"] == mine.sum() and r.metrics["replay_episodes"] == 2


def test_a_wrong_seed_plan_shows_as_a_mismatch() -> None:
    world = get_profile("reference")
    arrays, _ = _collect("reference", episodes=2, slots=2)
    r = replay_tracker_observations(world, arrays, EpisodeScheduler("test").seed_of, LidarConfig())
    assert np.median(r.max_obs_error) > 1e-2


def test_the_degraded_episodes_are_the_share_asked_in_any_stretch() -> None:
    from services.perceive.service import degraded_episodes

    d = degraded_episodes(1000, 0.3)
    assert d.sum() == pytest.approx(300, abs=1) and all(abs(d[k:k + 100].sum() - 30) <= 2 for k in range(0, 900, 100))
    assert not degraded_episodes(50, 0.0).any() and degraded_episodes(50, 1.0).all()
