"""The simulator client (services.sim.client) against the real simulator service, over an in-process bus.

The loopback bus encodes and decodes every message, as on the wire, and hands
each key's messages to its subscribers on a thread of that key's own: as over
Zenoh, messages of one key keep their order but keys do not keep theirs with
each other (RunFinished may be handled before the last TransitionBatch).
"""
from __future__ import annotations

import collections
import logging
import queue
import threading
import time
import types
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest

from adapters.bus import Counters, Received
from adapters.bus.ratelimit import RateLimitedLog
from contracts import ActionBatch, RunFinished, RunRequest, TransitionBatch, WorldsState, keys
from services.runtime import build_config
from services.sim.client import EpisodePlan, SimClient, WorldMismatch, policy_input
from services.sim.service import SimConfig, SimService
from services.sim.world_options import config_id
from services.trainer.service import EVAL_SEED_START, PeriodicEvaluator
from splc_domain.control import GoalPolicy, PolicyInput
from splc_domain.crowd import CrowdBatch, get_profile
from tests.conftest import wait_for

pytestmark = pytest.mark.unit
ROBOT = "t0"
WORLD = get_profile("reference")


class _Publisher:
    def __init__(self, bus: LoopbackBus, contract: type, key: str) -> None:
        self.bus, self.contract, self.key = bus, contract, key

    def publish(self, msg: Any) -> None:
        assert isinstance(msg, self.contract)
        self.bus.put(self.key, self.contract, msg.encode())

    def wait_for_subscribers(self, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while not self.bus.handlers[self.key]:
            if time.monotonic() > deadline:
                return False
            time.sleep(0.01)
        return True


class LoopbackBus:
    """What SimClient and SimService use of adapters.bus.Bus; records every message by key."""

    def __init__(self) -> None:
        self.counters = Counters()
        self.ratelog = RateLimitedLog(logging.getLogger("loopback"))
        self.handlers: dict[str, list[Callable[[Received[Any]], None]]] = collections.defaultdict(list)
        self.sent: dict[str, list[Any]] = collections.defaultdict(list)
        self._queues: dict[str, queue.SimpleQueue[tuple[type, bytes] | None]] = {}
        self._held: dict[str, list[tuple[type, bytes]]] = {}
        self._lock = threading.Lock()

    def publisher(self, contract: type, key: str, qos: object = None) -> _Publisher:
        return _Publisher(self, contract, key)

    def subscribe(self, contract: type, key: str, handler: Callable[[Received[Any]], None], qos: object = None,
                  capacity: int = 0) -> None:
        self.handlers[key].append(handler)

    def put(self, key: str, contract: type, payload: bytes) -> None:
        with self._lock:
            self.sent[key].append(contract.decode(payload))
            if key in self._held:
                self._held[key].append((contract, payload))
                return
            q = self._queues.get(key)
            if q is None:
                q = self._queues[key] = queue.SimpleQueue()
                threading.Thread(target=self._deliver, args=(key, q), daemon=True).start()
        q.put((contract, payload))

    def _deliver(self, key: str, q: queue.SimpleQueue[tuple[type, bytes] | None]) -> None:
        while (item := q.get()) is not None:
            contract, payload = item
            for handler in list(self.handlers[key]):
                handler(Received(contract.decode(payload), key, None))

    def hold(self, key: str) -> None:
        """Keep ``key``'s messages back until :meth:`release`."""
        with self._lock:
            self._held[key] = []

    def release(self, key: str) -> None:
        with self._lock:
            held = self._held.pop(key)
        for contract, payload in held:
            self.put(key, contract, payload)

    def close(self) -> None:
        for q in self._queues.values():
            q.put(None)


class CountingGoal(GoalPolicy):
    """The goal heuristic, counting its calls."""

    def __init__(self) -> None:
        super().__init__()
        self.calls = 0

    def act(self, x: PolicyInput) -> np.ndarray:
        self.calls += 1
        return super().act(x)


def key(contract: type) -> str:
    return keys.stream(ROBOT, contract.STREAM)  # type: ignore[attr-defined]


@pytest.fixture
def bus() -> Iterator[LoopbackBus]:
    b = LoopbackBus()
    yield b
    b.close()


@pytest.fixture
def start_sim(bus: LoopbackBus) -> Iterator[Callable[..., SimService]]:
    """A simulator service serving requests on the loopback bus, in a thread."""
    started: list[tuple[SimService, threading.Thread]] = []

    def start(**world: Any) -> SimService:
        svc = SimService(build_config(SimConfig, {"robot": ROBOT, "serve_requests": True, "worlds": 8, **world}), bus)  # type: ignore[arg-type]
        svc.setup()
        t = threading.Thread(target=svc.run, daemon=True)
        t.start()
        started.append((svc, t))
        return svc

    yield start
    for svc, t in started:
        svc.stopping.set()
        t.join(10)


def test_a_run_ends_once_every_episode_has_ended_with_the_worlds_dt(bus: LoopbackBus, start_sim: Callable[..., SimService]) -> None:
    start_sim()
    client = SimClient(bus, ROBOT, WORLD)  # type: ignore[arg-type]
    assert client.wait_for_simulator(5.0)
    result = client.run(GoalPolicy(), EpisodePlan("custom", 5, 22000), worlds=3, keep_episodes=2, timeout_s=120)
    assert result.complete and sorted(result.traces) == [0, 1, 2, 3, 4]
    assert all(t.outcome != 0 for t in result.traces.values())  # every trace holds its terminal step
    assert result.dt == WORLD.dt
    assert result.summary()["episodes"] == 5.0 and result.summary()["unfinished"] == 0.0
    assert result.kept and all((t.episode < 2).any() for t in result.kept)
    req, = bus.sent[key(RunRequest)]
    assert (req.seed_plan, req.seed_start, req.episodes, req.worlds, req.run_id) == ("custom", 22000, 5, 3, result.run_id)
    assert client.answered == len(bus.sent[key(WorldsState)])
    assert {a.source for a in bus.sent[key(ActionBatch)]} == {"goal"}


def test_run_finished_before_the_last_transitions_does_not_end_the_run(bus: LoopbackBus,
                                                                       start_sim: Callable[..., SimService]) -> None:
    start_sim()
    client = SimClient(bus, ROBOT, WORLD)  # type: ignore[arg-type]
    bus.hold(key(TransitionBatch))  # the simulator runs on (it needs no transitions back); the client sees none yet
    out: dict[str, Any] = {}
    t = threading.Thread(target=lambda: out.update(r=client.run(GoalPolicy(), EpisodePlan("custom", 3, 22000), worlds=3,
                                                                 timeout_s=120)))
    t.start()
    wait_for(lambda: bool(bus.sent[key(RunFinished)]), 120, "RunFinished")
    t.join(0.5)
    assert t.is_alive(), "the run ended on RunFinished while episode ends were still in flight"
    bus.release(key(TransitionBatch))
    t.join(30)
    assert not t.is_alive()
    r = out["r"]
    assert r.complete and len(r.traces) == 3 and all(tr.outcome != 0 for tr in r.traces.values())
    # whole traces: as many steps as the simulator took for them
    assert sum(tr.steps for tr in r.traces.values()) == bus.sent[key(RunFinished)][0].transitions


def test_a_state_of_another_world_is_refused(bus: LoopbackBus, start_sim: Callable[..., SimService]) -> None:
    start_sim(num_peds=5, answer_timeout_s=0.5)
    client = SimClient(bus, ROBOT, WORLD)  # type: ignore[arg-type]
    policy = CountingGoal()
    with pytest.raises(WorldMismatch, match=config_id(get_profile("reference", num_peds=5))):
        client.run(policy, EpisodePlan("custom", 2, 22000), worlds=2, timeout_s=60)
    assert client.refused >= 1 and policy.calls == 0 and not bus.sent[key(ActionBatch)]


def test_a_republished_state_gets_the_same_answer_without_asking_the_policy_again(bus: LoopbackBus) -> None:
    """The simulator republishes a state it got no answer to: perception in the loop must not see it twice."""
    client = SimClient(bus, ROBOT, WORLD)  # type: ignore[arg-type]
    policy = CountingGoal()
    batch = CrowdBatch(WORLD, [22000])
    state = WorldsState(
        tick=0, stamp_ns=0, config_id=client.config_id, slots=np.zeros(1, np.int32), episode=np.zeros(1, np.int64),
        seed=np.array([22000]), step=np.zeros(1, np.int32), reset_draws=batch.reset_draws, time_s=np.zeros(1),
        robot_pos=batch.robot_position, robot_vel=batch.robot_velocity, robot_theta=batch.robot_theta, robot_goal=batch.robot_goal,
        ped_pos=batch.ped_positions, ped_vel=batch.ped_velocities, ped_goal=batch.ped_goals, obs=batch.observe())

    def simulate(_r: Received[RunRequest]) -> None:
        for _ in range(2):  # unanswered in time: published again
            bus.publisher(WorldsState, key(WorldsState)).publish(state)

    bus.subscribe(RunRequest, key(RunRequest), simulate)
    r = client.run(policy, EpisodePlan("custom", 1, 22000), worlds=1, timeout_s=0.5)
    answers = bus.sent[key(ActionBatch)]
    assert not r.complete and policy.calls == 1 and len(answers) == 2
    assert answers[0].stamp_ns == answers[1].stamp_ns and np.array_equal(answers[0].actions, answers[1].actions)


def test_run_finished_with_fewer_episodes_ends_the_run_once_those_have_ended(bus: LoopbackBus) -> None:
    """A simulator that ran fewer episodes than asked (its own cap): its RunFinished count is the target."""
    client = SimClient(bus, ROBOT, WORLD)  # type: ignore[arg-type]

    def simulate(r: Received[RunRequest]) -> None:
        t = TransitionBatch(tick=0, stamp_ns=0, slots=np.zeros(1, np.int32), episode=np.zeros(1, np.int64), step=np.zeros(1, np.int32),
                            obs=np.zeros((1, 78), np.float32), action=np.zeros((1, 2), np.float32), reward=np.ones(1, np.float32),
                            next_obs=np.zeros((1, 78), np.float32), outcome=np.ones(1, np.int8), danger=np.zeros(1, bool),
                            dmin=np.ones(1, np.float32), goal_dist=np.zeros(1, np.float32), robot_pos=np.zeros((1, 2), np.float32),
                            next_robot_pos=np.ones((1, 2), np.float32), robot_goal=np.ones((1, 2), np.float32))
        bus.publisher(RunFinished, key(RunFinished)).publish(RunFinished(stamp_ns=0, run_id=r.msg.run_id, episodes=1, transitions=1,
                                                                          reason="request done"))
        time.sleep(0.2)  # the end of the one episode arrives after RunFinished
        bus.publisher(TransitionBatch, key(TransitionBatch)).publish(t)

    bus.subscribe(RunRequest, key(RunRequest), simulate)
    r = client.run(GoalPolicy(), EpisodePlan("custom", 4, 22000), worlds=4, timeout_s=30)
    assert r.complete and list(r.traces) == [0] and r.traces[0].outcome == 1 and r.wall_s < 10


def test_episode_plan_counts_what_the_simulator_runs() -> None:
    assert EpisodePlan("test", 600).count == 500 and EpisodePlan("val", 20).count == 20
    assert EpisodePlan("custom", 7, 22000).count == 7 and EpisodePlan("train", 3).count == 3
    with pytest.raises(ValueError):
        _ = EpisodePlan("nope", 3).count


def test_policy_input_of_a_state_carries_its_rows_and_episodes() -> None:
    batch = CrowdBatch(WORLD, [1000, 1001])
    s = WorldsState(tick=3, stamp_ns=0, config_id="x", slots=np.arange(2, dtype=np.int32), episode=np.array([4, 5]),
                    seed=np.array([1000, 1001]), step=np.array([0, 2], np.int32), reset_draws=batch.reset_draws,
                    time_s=np.zeros(2), robot_pos=batch.robot_position, robot_vel=batch.robot_velocity, robot_theta=batch.robot_theta,
                    robot_goal=batch.robot_goal, ped_pos=batch.ped_positions, ped_vel=batch.ped_velocities, ped_goal=batch.ped_goals,
                    obs=batch.observe())
    x = policy_input(s)
    assert len(x) == 2 and x.obs is not None and x.obs.shape == (2, 78) and x.episodes is not None
    assert x.episodes.episode.tolist() == [4, 5] and x.episodes.step.tolist() == [0, 2]
    tracked = np.ones((2, 78), np.float32)
    assert policy_input(s, tracked).obs is tracked


# -- the trainer's periodic evaluation on the client ---------------------------------------
def evaluator(bus: LoopbackBus, same_seeds: bool = False) -> PeriodicEvaluator:
    svc = types.SimpleNamespace(bus=bus, log=logging.getLogger("trainer"))
    return PeriodicEvaluator(svc, ROBOT, WORLD, same_seeds=same_seeds)  # type: ignore[arg-type]


def test_periodic_evaluation_seeds_follow_the_index(bus: LoopbackBus, start_sim: Callable[..., SimService]) -> None:
    start_sim()
    ev = evaluator(bus)
    m = ev(GoalPolicy(), 2, 3)
    assert set(m) == {"success", "collision", "timeout", "nav_time_s", "return"}
    assert m["success"] + m["collision"] + m["timeout"] == pytest.approx(1.0)
    req = bus.sent[key(RunRequest)][-1]
    assert (req.seed_plan, req.seed_start, req.episodes, req.worlds) == ("custom", EVAL_SEED_START + 6, 3, 3)
    same = evaluator(bus, same_seeds=True)
    kept = same(GoalPolicy(), 2, 3)  # keep_best: every evaluation on seeds 22000 + k
    assert bus.sent[key(RunRequest)][-1].seed_start == EVAL_SEED_START
    assert kept == pytest.approx(ev(GoalPolicy(), 0, 3), nan_ok=True)


def test_periodic_evaluation_without_a_simulator_is_skipped(bus: LoopbackBus) -> None:
    assert evaluator(bus)(GoalPolicy(), 0, 3) == {"skipped": 1.0}


class _ObservingGoalPolicy(GoalPolicy):
    """Drives to the goal and keeps every observation it was given."""

    def __init__(self) -> None:
        super().__init__()
        object.__setattr__(self, "obs_dim", WORLD.obs_dim)
        self.seen: list[np.ndarray] = []

    def act(self, x: PolicyInput) -> np.ndarray:
        self.seen.append(np.array(x.obs))
        return super().act(x)


def test_a_periodic_evaluation_on_the_tracker_asks_for_scans_and_feeds_the_tracks(
        bus: LoopbackBus, start_sim: Callable[..., SimService]) -> None:
    # keep_best then chooses the checkpoint on what the robot will see, not on the simulator's pedestrians.
    from splc_domain.control import FEATURES, PED_RADIUS_FEATURE

    start_sim()
    svc = types.SimpleNamespace(bus=bus, log=logging.getLogger("trainer"))
    ev = PeriodicEvaluator(svc, ROBOT, WORLD, perception="tracker")  # type: ignore[arg-type]
    policy = _ObservingGoalPolicy()
    m = ev(policy, 0, 2)
    assert m["success"] + m["collision"] + m["timeout"] == pytest.approx(1.0)
    assert bus.sent[key(RunRequest)][-1].lidar
    first = policy.seen[0].reshape(len(policy.seen[0]), -1, FEATURES)
    assert (first[:, :, PED_RADIUS_FEATURE] == 0).all()  # no track is confirmed on the first scan: every row absent
    later = np.concatenate([o.reshape(len(o), -1, FEATURES) for o in policy.seen[5:]])
    assert (later[:, :, PED_RADIUS_FEATURE] > 0).any()  # and then the tracks fill the rows
