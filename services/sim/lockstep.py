"""Lockstep mode: B worlds stepped together, one message per tick each way.

tick t: publish WorldsState(t) -> wait for ActionBatch(t) -> step every active
world -> publish TransitionBatch(t) and EpisodeEvents -> reset finished worlds
with the scheduler's next episodes. Collection is bound by simulation, not by
per-message overhead, because one message carries every world.

With a LiDAR (a RunRequest asking for ``lidar``) every WorldsState also carries one
scan per active world, rendered before the step with the realtime simulator's sensor
model (two swinging legs per pedestrian, RPLIDAR A1-like ranges and noise;
:class:`adapters.sim.world_scans.WorldScanner`). Outcomes are still judged on the
true state.
"""
from __future__ import annotations

import queue
import time

import numpy as np

from adapters.bus import Bus
from adapters.sim.lidar import LidarConfig
from adapters.sim.world_scans import WorldScanner
from contracts import ActionBatch, EpisodeEvent, RunFinished, TransitionBatch, WorldsState, keys
from splc_domain.crowd import CrowdBatch, CrowdConfig, Outcome
from splc_domain.episodes import EpisodeMetrics, EpisodeScheduler
from services.sim.world_options import config_id

OUTCOME_NAMES = {int(Outcome.SUCCESS): "success", int(Outcome.COLLISION): "collision", int(Outcome.TIMEOUT): "timeout"}


def action_bounds(cfg: CrowdConfig) -> tuple[np.ndarray, np.ndarray]:
    return np.array(cfg.action_low), np.array(cfg.action_high)


class LockstepStreams:
    """The publishers and the answer queue of a simulator, shared by its successive runs."""

    def __init__(self, bus: Bus, robot: str) -> None:
        self.state_pub = bus.publisher(WorldsState, keys.stream(robot, WorldsState.STREAM))
        self.trans_pub = bus.publisher(TransitionBatch, keys.stream(robot, TransitionBatch.STREAM))
        self.event_pub = bus.publisher(EpisodeEvent, keys.stream(robot, EpisodeEvent.STREAM))
        self.done_pub = bus.publisher(RunFinished, keys.stream(robot, RunFinished.STREAM))
        self.answers: queue.SimpleQueue[ActionBatch] = queue.SimpleQueue()
        bus.subscribe(ActionBatch, keys.stream(robot, ActionBatch.STREAM), lambda r: self.answers.put(r.msg))

    def drain(self) -> None:
        """Forget answers left over from an earlier run."""
        while not self.answers.empty():
            self.answers.get_nowait()


class LockstepRunner:
    def __init__(self, streams: LockstepStreams, world: CrowdConfig, slots: int, scheduler: EpisodeScheduler,
                 log: object, answer_timeout_s: float = 5.0, run_id: str = "config", lidar: LidarConfig | None = None) -> None:
        self.world, self.scheduler, self.log, self.run_id = world, scheduler, log, run_id
        self.answer_timeout_s = answer_timeout_s
        self.config_id = config_id(world)
        self.lo, self.hi = action_bounds(world)
        self.batch = CrowdBatch(world, [0] * slots)
        self.metrics = EpisodeMetrics(slots)
        self.scanner = WorldScanner(slots, world.num_peds, lidar) if lidar is not None else None
        self.active = np.zeros(slots, dtype=bool)
        self.episode = np.zeros(slots, dtype=np.int64)
        self.tick = 0
        self.transitions = 0
        self.finished_episodes = 0
        self.retries = 0
        self.stale_answers = 0
        streams.drain()
        self._answers = streams.answers
        self.state_pub, self.trans_pub = streams.state_pub, streams.trans_pub
        self.event_pub, self.done_pub = streams.event_pub, streams.done_pub

    # -- episodes -------------------------------------------------------------------
    def _start(self, slot: int) -> bool:
        nxt = self.scheduler.start()
        if nxt is None:
            self.active[slot] = False
            return False
        ep, seed = nxt
        self.batch.reset(slot, seed)
        self.metrics.reset(slot)
        if self.scanner is not None:
            self.scanner.reset(slot, seed, self.batch.ped_velocities[slot])
        self.active[slot], self.episode[slot] = True, ep
        self.event_pub.publish(EpisodeEvent(stamp_ns=time.time_ns(), event="start", slot=slot, episode=ep, seed=seed,
                                            outcome="running", steps=0, time_s=0.0, metrics={}))
        return True

    def start_all(self) -> None:
        for slot in range(self.batch.num_worlds):
            if not self._start(slot):
                break

    # -- one tick -------------------------------------------------------------------
    def _state(self, rows: np.ndarray, obs: np.ndarray) -> WorldsState:
        b = self.batch
        scan: dict[str, object] = {}
        if self.scanner is not None:
            lc = self.scanner.lidar
            pose = np.column_stack([b.robot_position[rows], b.robot_theta[rows]])
            scan = dict(scans=self.scanner.render(rows, pose, b.ped_positions[rows], b.ped_velocities[rows]),
                        scan_angle_min=lc.angle_min, scan_angle_increment=lc.angle_increment,
                        scan_range_min=lc.range_min, scan_range_max=lc.range_max)
        return WorldsState(
            tick=self.tick, stamp_ns=time.time_ns(), config_id=self.config_id, slots=rows.astype(np.int32),
            episode=self.episode[rows], seed=b.seeds[rows], step=b.step_index[rows].astype(np.int32),
            reset_draws=b.reset_draws[rows], time_s=b.global_time[rows], robot_pos=b.robot_position[rows],
            robot_vel=b.robot_velocity[rows], robot_theta=b.robot_theta[rows], robot_goal=b.robot_goal[rows],
            ped_pos=b.ped_positions[rows], ped_vel=b.ped_velocities[rows], ped_goal=b.ped_goals[rows], obs=obs[rows],
            **scan)  # type: ignore[arg-type]

    def _await_answer(self, state: WorldsState, stopping: object) -> ActionBatch | None:
        while not stopping.is_set():  # type: ignore[attr-defined]
            try:
                msg = self._answers.get(timeout=self.answer_timeout_s)
            except queue.Empty:
                self.retries += 1
                self.log.warning("no actions for tick %d after %.1f s: publishing the state again", self.tick, self.answer_timeout_s)  # type: ignore[attr-defined]
                self.state_pub.publish(state)
                continue
            if msg.tick != self.tick:
                self.stale_answers += 1
                continue
            if not np.array_equal(np.sort(msg.slots), state.slots):
                self.stale_answers += 1
                self.log.warning("actions for tick %d name other worlds: ignored", self.tick)  # type: ignore[attr-defined]
                continue
            return msg
        return None

    def step(self, stopping: object) -> bool:
        """One tick; False when every episode of the budget has ended (or on stop)."""
        rows = np.flatnonzero(self.active)
        if rows.size == 0:
            return False
        b = self.batch
        obs = b.observe()
        state = self._state(rows, obs)
        self.state_pub.publish(state)
        answer = self._await_answer(state, stopping)
        if answer is None:
            return False
        actions = np.zeros((b.num_worlds, 2))
        actions[answer.slots] = np.clip(answer.actions, self.lo, self.hi)  # what the world executes
        before = b.robot_position.copy()
        steps = b.step_index.copy()
        res = b.step(actions)
        if self.scanner is not None:
            self.scanner.advance(b.ped_velocities, self.world.dt)
        next_obs = b.observe()
        after = b.robot_position
        goal_dist = np.linalg.norm(after - b.robot_goal, axis=1)
        moved = np.linalg.norm(after - before, axis=1)
        self.trans_pub.publish(TransitionBatch(
            tick=self.tick, stamp_ns=time.time_ns(), slots=rows.astype(np.int32), episode=self.episode[rows],
            step=steps[rows].astype(np.int32), obs=obs[rows], action=actions[rows].astype(np.float32),
            reward=res.reward[rows].astype(np.float32), next_obs=next_obs[rows], outcome=res.outcome[rows],
            danger=res.danger[rows], dmin=np.maximum(res.dmin[rows], -1e3).astype(np.float32),
            goal_dist=goal_dist[rows].astype(np.float32), robot_pos=before[rows].astype(np.float32),
            next_robot_pos=after[rows].astype(np.float32), robot_goal=b.robot_goal[rows].astype(np.float32)))
        self.metrics.add(rows, steps[rows], res.reward[rows], moved[rows], res.dmin[rows], res.danger[rows])
        self.scheduler.count_step(rows.size)
        self.transitions += rows.size
        self.tick += 1
        for slot in rows[res.done[rows]]:
            self._end(int(slot), int(res.outcome[slot]), int(steps[slot]) + 1)
            self._start(int(slot))
        return bool(self.active.any())

    def _end(self, slot: int, outcome: int, steps: int) -> None:
        ep = int(self.episode[slot])
        self.scheduler.finish(ep)
        self.finished_episodes += 1
        self.event_pub.publish(EpisodeEvent(
            stamp_ns=time.time_ns(), event="end", slot=slot, episode=ep, seed=int(self.batch.seeds[slot]),
            outcome=OUTCOME_NAMES[outcome], steps=steps, time_s=float(self.batch.global_time[slot]),
            metrics=self.metrics.summary(slot)))

    def finish(self, reason: str) -> None:
        self.done_pub.publish(RunFinished(stamp_ns=time.time_ns(), run_id=self.run_id, episodes=self.finished_episodes,
                                          transitions=self.transitions, reason=reason))
