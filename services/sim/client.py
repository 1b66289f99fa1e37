"""The client side of a simulator serving requests: a policy on a plan of episodes in, their traces out.

Used by the evaluator and the trainer's periodic evaluation. The protocol, whose
other side is :mod:`services.sim.lockstep`: the client publishes a RunRequest;
the simulator publishes WorldsState(t) of every active world and waits for the
client's ActionBatch(t); after the step it publishes TransitionBatch(t), whose
rows with a terminal outcome end their episodes, and finally RunFinished.

**World identity.** The client is built with the world its job was configured
with (``WorldOptions.crowd_config()``, a trainer's ``eval_profile``). Each
WorldsState names the simulator's world by ``config_id`` (a hash of its whole
CrowdConfig); a state of another world is not answered and the run ends with
:class:`WorldMismatch`, since its outcomes would be read against the wrong
world. With the ids equal, the traces' time step is this world's ``dt``: it is
not on the wire, and needs no literal.

**Completion.** A run is over when every episode it covers has had its
terminal step, or once RunFinished has arrived and as many episodes have ended
as it reports (a simulator that ran fewer). The transitions and RunFinished
travel on different keys and subscriber threads, so RunFinished can be handled
before the last transitions; counting episode ends, rather than waiting a
fixed time after RunFinished, is what makes the traces whole.
"""
from __future__ import annotations

import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from contracts import ActionBatch, RunFinished, RunRequest, TransitionBatch, WorldsState, keys
from contracts.errors import SplcError
from services.sim.world_options import config_id
from splc_domain.control import EpisodeKeys, Policy, PolicyInput
from splc_domain.crowd import CrowdConfig
from splc_domain.episodes import EpisodeScheduler
from splc_domain.evaluation import EpisodeTrace, summarize

if TYPE_CHECKING:
    from adapters.bus import Bus, Received

Observe = Callable[[WorldsState], np.ndarray]
"""(B, obs_dim) observations of a state's rows, in place of the simulator's (perception in the loop)."""


class WorldMismatch(SplcError, RuntimeError):
    """The simulator runs another world than the one the client was configured with."""


def policy_input(s: WorldsState, obs: np.ndarray | None = None) -> PolicyInput:
    """A state's rows for the policy port; ``obs`` replaces the simulator's observation."""
    return PolicyInput(obs=np.asarray(s.obs) if obs is None else obs, robot_pos=s.robot_pos, robot_vel=s.robot_vel,
                       robot_theta=s.robot_theta, robot_goal=s.robot_goal, ped_pos=s.ped_pos, ped_vel=s.ped_vel,
                       episodes=EpisodeKeys(s.episode, s.seed, s.reset_draws, s.step))


@dataclass(frozen=True)
class EpisodePlan:
    """The episodes of a run: the first ``episodes`` of a seed plan (test 1000 + k, val 0 + k, train 2000 + k,
    custom ``seed_start`` + k)."""

    seed_plan: str
    episodes: int
    seed_start: int = 0

    @property
    def count(self) -> int:
        """Episodes the simulator runs: the simulator's own scheduler caps the test and val plans at their size."""
        start = self.seed_start if self.seed_plan == "custom" else None
        return EpisodeScheduler(self.seed_plan, start, self.episodes).episodes


@dataclass(frozen=True)
class RunResult:
    run_id: str
    traces: dict[int, EpisodeTrace]
    """By episode id (0 .. count - 1, in the plan's order)."""
    kept: list[TransitionBatch]
    """The TransitionBatches with rows of the first ``keep_episodes`` episodes."""
    complete: bool
    """Every episode ended (False: stopped or timed out first)."""
    wall_s: float
    dt: float
    """The world's time step, s."""

    def summary(self) -> dict[str, float]:
        """Table III and social metrics of the traced episodes (:func:`splc_domain.evaluation.summarize`)."""
        return summarize(list(self.traces.values()), self.dt)


@dataclass
class _Run:
    run_id: str
    policy: Policy
    observe: Observe | None
    expected: int
    keep_episodes: int
    traces: dict[int, EpisodeTrace] = field(default_factory=dict)
    ended: set[int] = field(default_factory=set)
    kept: list[TransitionBatch] = field(default_factory=list)
    finished: RunFinished | None = None
    foreign: str | None = None
    last: ActionBatch | None = None

    def complete(self) -> bool:
        if len(self.ended) >= self.expected:
            return True
        return self.finished is not None and len(self.ended) >= self.finished.episodes


class SimClient:
    """Runs policies in a simulator serving requests on ``robot``'s streams, one run at a time."""

    def __init__(self, bus: Bus, robot: str, world: CrowdConfig, run_prefix: str = "run") -> None:
        self.bus, self.robot, self.world, self.run_prefix = bus, robot, world, run_prefix
        self.config_id = config_id(world)
        self.answered = 0
        self.refused = 0
        self._cond = threading.Condition()
        self._run: _Run | None = None
        self._latest: _Run | None = None
        self._request = bus.publisher(RunRequest, keys.stream(robot, RunRequest.STREAM))
        self._actions = bus.publisher(ActionBatch, keys.stream(robot, ActionBatch.STREAM))
        bus.subscribe(WorldsState, keys.stream(robot, WorldsState.STREAM), self._on_state)
        bus.subscribe(TransitionBatch, keys.stream(robot, TransitionBatch.STREAM), self._on_transitions)
        bus.subscribe(RunFinished, keys.stream(robot, RunFinished.STREAM), self._on_finished)

    @property
    def traced(self) -> int:
        """Episodes traced so far by the current (or last) run."""
        run = self._latest
        return len(run.traces) if run is not None else 0

    def wait_for_simulator(self, timeout_s: float) -> bool:
        """Whether a simulator serving requests subscribed within ``timeout_s``."""
        return self._request.wait_for_subscribers(timeout_s)

    def run(self, policy: Policy, plan: EpisodePlan, worlds: int, *, observe: Observe | None = None, lidar: bool = False,
            keep_episodes: int = 0, timeout_s: float | None = None, stopping: threading.Event | None = None) -> RunResult:
        """Run ``plan`` on up to ``worlds`` worlds at once, answering every state with ``policy``.

        ``observe`` builds the policy's observation from a state (``lidar`` asks for the scans it may need).
        Returns when the run is complete, or early (``complete`` False) after ``timeout_s`` or on ``stopping``;
        raises :class:`WorldMismatch` when the simulator's world is not the client's.
        """
        run = _Run(f"{self.run_prefix}-{uuid.uuid4().hex[:8]}", policy, observe, plan.count, keep_episodes)
        with self._cond:
            if self._run is not None:
                raise RuntimeError(f"run {self._run.run_id} is still in progress")
            self._run = self._latest = run
        t0 = time.perf_counter()
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        try:
            self._request.publish(RunRequest(stamp_ns=time.time_ns(), run_id=run.run_id, seed_plan=plan.seed_plan,
                                             seed_start=plan.seed_start, episodes=plan.episodes, worlds=worlds, lidar=lidar))
            with self._cond:
                while run.foreign is None and not run.complete():
                    if stopping is not None and stopping.is_set():
                        break
                    left = 0.2 if deadline is None else min(0.2, deadline - time.monotonic())
                    if left <= 0:
                        break
                    self._cond.wait(left)  # woken by every transition; the bound only lets stop and deadline be seen
        finally:
            with self._cond:
                self._run = None
        if run.foreign is not None:
            raise WorldMismatch(f"the simulator on {self.robot} runs world {run.foreign}, not this job's {self.config_id}: "
                                f"give both the same profile and world options")
        # No handler touches ``run`` any more: they all found ``self._run`` cleared.
        return RunResult(run.run_id, run.traces, run.kept, run.complete(), time.perf_counter() - t0, self.world.dt)

    # -- bus handlers (subscriber threads) --------------------------------------------
    def _on_state(self, r: Received[WorldsState]) -> None:
        s = r.msg
        with self._cond:
            run = self._run
            if run is None:
                return
            if s.config_id != self.config_id:
                run.foreign = s.config_id
                self.refused += 1
                self._cond.notify_all()
                self.bus.ratelog.warning("config", "world %s on %s is not the client's %s: not answered",
                                         s.config_id, self.robot, self.config_id)
                return
        last = run.last
        if last is not None and last.tick == s.tick and np.array_equal(last.slots, s.slots):
            self._actions.publish(last)  # the simulator republished a state: the same answer, the perception not fed twice
            return
        obs = None if run.observe is None else run.observe(s)
        actions = np.asarray(run.policy.act(policy_input(s, obs)), dtype=np.float64)
        run.last = ActionBatch(tick=s.tick, stamp_ns=time.time_ns(), slots=s.slots, actions=actions, source=run.policy.name)
        self._actions.publish(run.last)
        self.answered += 1

    def _on_transitions(self, r: Received[TransitionBatch]) -> None:
        t = r.msg
        with self._cond:
            run = self._run
            if run is None:
                return
            if (t.episode < run.keep_episodes).any():
                run.kept.append(t)
            for i, ep in enumerate(t.episode.tolist()):
                trace = run.traces.setdefault(ep, EpisodeTrace(seed=ep))
                trace.add_step(t.robot_pos[i], t.next_robot_pos[i], float(t.dmin[i]), bool(t.danger[i]), float(t.reward[i]),
                               int(t.outcome[i]))
                if trace.outcome:
                    run.ended.add(ep)
            self._cond.notify_all()

    def _on_finished(self, r: Received[RunFinished]) -> None:
        with self._cond:
            run = self._run
            if run is not None and r.msg.run_id == run.run_id:
                run.finished = r.msg
                self._cond.notify_all()
