"""The policy service's pieces without processes: policy loading, the tick's gating and frames.

A stand-in bus records publishers and subscriptions; messages are handed to
the handlers directly and the loop's ``tick`` is called by hand.
"""
from __future__ import annotations

import logging
import math
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pytest

from adapters.bus import Counters, Received
from adapters.bus.ratelimit import RateLimitedLog
from contracts import NavGoal, Odometry, Pedestrians, PolicyAction, keys
from adapters.learning.offline_rl.policy import AgentPolicy
from services.policy.policies import live_input, load_checkpoint_policy, parse_spec
from services.policy.service import PolicyConfig, PolicyService
from services.runtime import ConfigError, build_config
from splc_domain.control import GoalPolicy, PolicyInput, observation_for_policy

pytestmark = pytest.mark.unit


class FakePublisher:
    def __init__(self) -> None:
        self.sent: list[Any] = []

    def publish(self, msg: Any) -> None:
        self.sent.append(msg)


class FakeBus:
    def __init__(self) -> None:
        self.pubs: dict[str, FakePublisher] = {}
        self.subs: dict[str, Callable[[Received[Any]], None]] = {}
        self.counters = Counters()
        self.ratelog = RateLimitedLog(logging.getLogger("test"))

    def publisher(self, contract: type, key: str, qos: object = None) -> FakePublisher:
        return self.pubs.setdefault(key, FakePublisher())

    def subscribe(self, contract: type, key: str, handler: Callable[[Received[Any]], None], qos: object = None,
                  capacity: int = 0) -> None:
        self.subs[key] = handler

    def feed(self, key: str, msg: Any) -> None:
        self.subs[key](Received(msg, key, None))


def odom(x: float = 0.0, y: float = -4.0, yaw: float = math.pi / 2, vx: float = 0.0) -> Odometry:
    return Odometry(stamp_ns=time.time_ns(), frame_id="odom", x=x, y=y, yaw=yaw, vx=vx, vy=0.0, wz=0.0)


def peds(pos: np.ndarray) -> Pedestrians:
    n = len(pos)
    return Pedestrians(stamp_ns=time.time_ns(), frame_id="odom", source="truth", ids=np.arange(n, dtype=np.int32),
                       position=np.asarray(pos, dtype=np.float64).reshape(n, 2), velocity=np.zeros((n, 2)),
                       covariance=np.zeros((n, 4, 4), dtype=np.float32), radius=np.full(n, 0.3, dtype=np.float32))


def goal(x: float = 0.0, y: float = 4.0, episode: int = 0) -> NavGoal:
    return NavGoal(stamp_ns=time.time_ns(), frame_id="odom", x=x, y=y, tolerance=0.3, episode=episode)


def service(**cfg: Any) -> tuple[PolicyService, FakeBus]:
    bus = FakeBus()
    svc = PolicyService(build_config(PolicyConfig, cfg), bus)  # type: ignore[arg-type]
    svc.setup()
    return svc, bus


def feed_all(bus: FakeBus, o: Odometry, g: NavGoal, p: Pedestrians, perception: str = "peds/truth") -> None:
    bus.feed(keys.stream("sim0", "odom"), o)
    bus.feed(keys.stream("sim0", "goal"), g)
    bus.feed(keys.stream("sim0", perception), p)


def test_parse_spec() -> None:
    assert parse_spec("goal") == ("goal", "")
    assert parse_spec("artifact:" + "ab" * 32) == ("artifact", "ab" * 32)
    assert parse_spec("runs/x.pt") == ("path", "runs/x.pt")
    with pytest.raises(ValueError):
        parse_spec("artifact:123")


def test_config_fails_fast_on_a_missing_checkpoint() -> None:
    with pytest.raises(ConfigError, match="policy"):
        build_config(PolicyConfig, {"policy": "/no/such/file.pt"})
    with pytest.raises(ConfigError, match="policy"):
        build_config(PolicyConfig, {"policy": "artifact:xyz"})


def test_nothing_is_published_without_inputs_or_on_stale_inputs() -> None:
    svc, bus = service()
    assert svc.tick() is None and svc.skipped["no_input"] == 1
    feed_all(bus, odom(), goal(), peds(np.zeros((0, 2))))
    assert svc.tick() is not None
    svc._odom = (svc._odom[0], time.monotonic() - 1.0)  # type: ignore[index]
    assert svc.tick() is None and svc.skipped["stale_input"] == 1


def test_goal_heuristic_publishes_toward_the_goal_and_zero_at_the_goal() -> None:
    svc, bus = service(perception="tracker")
    feed_all(bus, odom(), goal(), peds(np.array([[3.0, 3.0]])), "peds/tracked")
    msg = svc.tick()
    assert isinstance(msg, PolicyAction) and msg.kinematics == "holonomic" and msg.policy == "goal"
    np.testing.assert_allclose(msg.action, [0.0, 1.0], atol=1e-12)
    assert bus.pubs[keys.stream("sim0", "policy/action")].sent == [msg]
    bus.feed(keys.stream("sim0", "odom"), odom(y=3.9))
    msg = svc.tick()
    assert msg is not None and (msg.action == 0).all() and svc.at_goal == 1


class Upward:
    """A stand-in trained policy: always 'toward the goal' as in its training worlds (+y)."""

    name, kinematics, obs_dim = "upward", "holonomic", 0

    def __init__(self) -> None:
        self.states: list[PolicyInput] = []

    def act(self, x: PolicyInput) -> np.ndarray:
        self.states.append(x)
        return np.array([[0.0, 1.0]])


def test_goal_anchored_frame_makes_a_turtlebot_odom_look_like_the_training_world() -> None:
    svc, bus = service(holonomic_frame="goal_anchored")
    svc.policy = up = Upward()
    feed_all(bus, odom(x=0.0, y=0.0, yaw=0.0), goal(8.0, 0.0), peds(np.array([[4.0, 1.0]])))  # TurtleBot: goal along +x
    msg = svc.tick()
    assert svc.rotation == pytest.approx(math.pi / 2)
    s = up.states[-1]
    np.testing.assert_allclose(s.robot_goal - s.robot_pos, [[0.0, 8.0]], atol=1e-12)  # the policy sees its goal straight up
    assert s.robot_theta[0] == pytest.approx(math.pi / 2)
    np.testing.assert_allclose(s.ped_pos, [[[-1.0, 4.0]]], atol=1e-12)
    assert msg is not None
    np.testing.assert_allclose(msg.action, [1.0, 0.0], atol=1e-12)  # and its action points at the goal in odom
    svc2, bus2 = service()  # the default odom frame leaves everything alone
    svc2.policy = up2 = Upward()
    feed_all(bus2, odom(x=0.0, y=0.0, yaw=0.0), goal(8.0, 0.0), peds(np.array([[4.0, 1.0]])))
    np.testing.assert_allclose(svc2.tick().action, [0.0, 1.0])  # type: ignore[union-attr]
    assert svc2.rotation == 0.0 and up2.states[-1].robot_theta[0] == 0.0


def test_non_finite_actions_are_not_published() -> None:
    svc, bus = service()

    class Broken(Upward):
        def act(self, x: PolicyInput) -> np.ndarray:
            return np.array([[math.nan, 0.0]])

    svc.policy = Broken()
    feed_all(bus, odom(), goal(), peds(np.zeros((0, 2))))
    assert svc.tick() is None and svc.skipped["non_finite"] == 1


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from adapters.learning.offline_rl.checkpoint import save_checkpoint
    from adapters.learning.offline_rl.config import IQLConfig
    from adapters.learning.offline_rl.registry import make_agent

    agent = make_agent("iql", IQLConfig(kinematics="unicycle", hidden=32, enc_width=32, enc_ffn=64))
    return save_checkpoint(tmp_path_factory.mktemp("ckpt") / "tiny.pt", agent)


def test_checkpoint_policy_acts_on_the_simulators_observation(checkpoint: Path) -> None:
    from adapters.learning.offline_rl.checkpoint import load_checkpoint

    pol = load_checkpoint_policy(checkpoint, "tiny.pt")
    assert isinstance(pol, AgentPolicy) and pol.kinematics == "unicycle" and pol.num_peds == 6
    robot, vel, goal_xy = np.array([0.0, -4.0]), np.array([0.0, 0.3]), np.array([0.0, 4.0])
    peds_xy, peds_vel = np.array([[1.0, 0.0], [2.0, 1.0]]), np.zeros((2, 2))
    a = pol.act(live_input(pol, robot, vel, math.pi / 2, goal_xy, peds_xy, peds_vel))
    obs = observation_for_policy(robot, vel, math.pi / 2, goal_xy, peds_xy, peds_vel, "unicycle")
    want = load_checkpoint(checkpoint, "cpu").act(obs[None], deterministic=True, bearing=math.pi / 2)
    np.testing.assert_allclose(a, want, rtol=1e-6)
    assert a.shape == (1, 2) and 0.0 <= a[0, 0] <= 1.0 and -1.0 <= a[0, 1] <= 1.0


def test_policy_service_runs_a_checkpoint(checkpoint: Path) -> None:
    svc, bus = service(policy=str(checkpoint))
    assert svc.policy.name == "tiny.pt" and svc.policy.kinematics == "unicycle"
    feed_all(bus, odom(), goal(), peds(np.array([[1.0, -3.0]])))
    msg = svc.tick()
    assert msg is not None and msg.kinematics == "unicycle" and np.isfinite(msg.action).all()


def test_goal_policy_kinematics_setting() -> None:
    svc, _ = service(kinematics="unicycle")
    assert isinstance(svc.policy, GoalPolicy) and svc.policy.kinematics == "unicycle"
