"""Perception in the loop without a bus: the lockstep runner renders scans, the evaluator's
TrackedPerception turns them into the policy's observation as the robot does."""
from __future__ import annotations

import logging
import queue

import numpy as np
import pytest

from adapters.sim.lidar import LidarConfig
from contracts import ActionBatch, WorldsState
from services.evaluator.perception import TrackedPerception, observation_from_pedestrians
from services.evaluator.service import EvaluatorConfig
from services.runtime import ConfigError, build_config
from services.sim.lockstep import LockstepRunner
from splc_domain.crowd import get_profile
from splc_domain.episodes import EpisodeScheduler

pytestmark = pytest.mark.unit


class _Pub:
    def __init__(self, on_publish: object = None) -> None:
        self.sent: list[object] = []
        self.on_publish = on_publish

    def publish(self, msg: object) -> None:
        self.sent.append(msg)
        if self.on_publish is not None:
            self.on_publish(msg)  # type: ignore[operator]


class _Streams:
    """What LockstepRunner needs of LockstepStreams; states are answered synchronously by ``answer``."""

    def __init__(self, answer: object) -> None:
        self.answers: queue.SimpleQueue[ActionBatch] = queue.SimpleQueue()
        self.state_pub = _Pub(lambda s: self.answers.put(answer(s)))  # type: ignore[operator]
        self.trans_pub, self.event_pub, self.done_pub = _Pub(), _Pub(), _Pub()

    def drain(self) -> None:
        pass


class _Never:
    def is_set(self) -> bool:
        return False


def test_lockstep_tracker_observations_reset_per_episode_and_match_the_truth_format() -> None:
    world = get_profile("reference")
    perception = TrackedPerception(world, world.num_peds)
    states: list[WorldsState] = []
    observed: list[np.ndarray] = []

    def answer(s: WorldsState) -> ActionBatch:
        states.append(s)
        obs = perception.observe(s)
        observed.append(obs)
        to_goal = s.robot_goal - s.robot_pos
        act = 0.6 * to_goal / np.maximum(np.linalg.norm(to_goal, axis=1, keepdims=True), 1e-9)
        return ActionBatch(tick=s.tick, stamp_ns=0, slots=s.slots, actions=act, source="test")

    streams = _Streams(answer)
    runner = LockstepRunner(streams, world, 2, EpisodeScheduler("test", None, 3), logging.getLogger("test"),  # type: ignore[arg-type]
                            lidar=LidarConfig())
    runner.start_all()
    while runner.step(_Never()):
        pass
    assert runner.finished_episodes == 3
    for s, obs in zip(states, observed):
        assert s.scans is not None and s.scans.shape == (len(s.slots), 360) and s.scans.dtype == np.float32
        assert s.scan_angle_min == pytest.approx(-np.pi) and s.scan_range_max == 12.0
        assert obs.shape == s.obs.shape
        for i in range(len(s.slots)):
            # the robot-path builder on the true pedestrians gives exactly the simulator's observation
            truth = observation_from_pedestrians(world, s, i, s.ped_pos[i], s.ped_vel[i], world.num_peds)
            assert np.array_equal(truth, s.obs[i])
            if s.step[i] == 0:  # a fresh tracker confirms nothing on its first scan: every pedestrian a dummy
                rows = obs[i].reshape(world.num_peds, 13)
                assert np.allclose(rows[:, 6:8], [-10.0, 0.0]) and np.allclose(rows[:, 8:10], 0.0)
    assert {int(e) for s in states for e in s.episode} == {0, 1, 2} and 2 in perception.episode_of.values()  # a slot ran two
    m = perception.metrics()
    assert m["tracking_scans"] == sum(len(s.slots) for s in states)
    assert 2.0 < m["tracking_tracks_per_step"] <= 8.0
    assert 0.5 < m["tracking_recall_3m"] <= 1.0 and m["tracking_position_rmse_m"] < 0.3
    assert 0.0 < m["tracking_obs_differs"] <= 1.0 and m["tracking_padded_peds_per_step"] > 0.0


def test_a_state_without_scans_is_refused() -> None:
    world = get_profile("reference")
    s = WorldsState(tick=0, stamp_ns=0, config_id="x", slots=np.array([0], np.int32), episode=np.array([0]), seed=np.array([1000]),
                    step=np.array([0], np.int32), reset_draws=np.array([0]), time_s=np.array([0.0]), robot_pos=np.zeros((1, 2)),
                    robot_vel=np.zeros((1, 2)), robot_theta=np.zeros(1), robot_goal=np.ones((1, 2)), ped_pos=np.zeros((1, 6, 2)),
                    ped_vel=np.zeros((1, 6, 2)), ped_goal=np.zeros((1, 6, 2)), obs=np.zeros((1, 78), np.float32))
    with pytest.raises(ValueError, match="lidar"):
        TrackedPerception(world, 6).observe(s)
    assert WorldsState.decode(s.encode()) == s and s.scans is None  # v2 without scans round-trips


def test_tracker_perception_needs_a_learned_policy() -> None:
    with pytest.raises(ConfigError, match="perception"):
        build_config(EvaluatorConfig, {"policy": "behaviour", "perception": "tracker"})
    assert build_config(EvaluatorConfig, {"policy": "x.pt", "perception": "tracker"}).perception == "tracker"
