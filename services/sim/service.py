"""The simulator service (``python -m services.sim``)."""
from __future__ import annotations

import dataclasses
import queue
import time

from adapters.sim.lidar import LidarConfig
from contracts import RunRequest, TransitionBatch, WorldsState, keys
from services.runtime import ConfigError, Service, opt
from services.sim.lockstep import LockstepRunner, LockstepStreams
from services.sim.world_options import WorldOptions
from splc_domain.episodes import EpisodeScheduler


@dataclasses.dataclass(frozen=True)
class SimConfig(WorldOptions):
    stepping: str = opt("lockstep", choices=("lockstep", "realtime"))
    """lockstep: step as soon as the commander answers (collection, evaluation); realtime: paced at the time step."""
    worlds: int = opt(64, ge=1, le=4096)
    """Worlds stepped together in lockstep mode."""
    seed_plan: str = opt("train", choices=("train", "test", "val", "custom"))
    """Episode seeds: train 2000+k, test 1000-1499, val 0-99, custom seed_start+k."""
    seed_start: int | None = None
    """First seed of a custom seed plan."""
    episodes: int = opt(0, ge=0)
    """Stop after this many episodes (0: no limit; test and val plans stop at their size)."""
    transitions: int = opt(0, ge=0)
    """Stop starting episodes once this many transitions are covered (0: no limit)."""
    require_recorder: bool = False
    """Wait until a recorder subscribes to the transition stream before the first tick (no startup loss)."""
    start_timeout_s: float = opt(120.0, gt=0)
    """How long to wait for the commander (and recorder) to subscribe."""
    answer_timeout_s: float = opt(5.0, gt=0)
    """Republish the state if no actions arrive within this time."""
    exit_when_done: bool = False
    """Exit once the budget is spent (otherwise stay up, idle, until stopped)."""
    serve_requests: bool = False
    """Lockstep: idle until a RunRequest arrives, run it, answer RunFinished, repeat (evaluation, periodic checks)."""
    realtime_speed: float = opt(1.0, gt=0, le=100)
    """Realtime mode: simulated seconds per wall second (1 = real time)."""
    lidar_noise_m: float = opt(LidarConfig.noise_std, ge=0)
    """LiDAR range noise std, m (realtime mode, and lockstep runs whose RunRequest asks for lidar)."""
    lidar_dropout: float = opt(LidarConfig.dropout, ge=0, lt=1)
    """Share of LiDAR beams that return nothing, drawn per beam (0: the default sensor; a harsher one, e.g. 0.1)."""
    lidar_hz: float = opt(LidarConfig.rate_hz, ge=1, le=10)
    """Realtime mode: LiDAR scan rate (RPLIDAR A1: 5.5 Hz)."""

    def validate(self) -> None:
        super().validate()
        if self.seed_plan == "custom" and self.seed_start is None:
            raise ConfigError("seed_start: needed with seed_plan = custom")


class SimService(Service[SimConfig]):
    """Crowd simulator: ORCA pedestrians, one robot per world, many worlds per process."""

    kind = "sim"
    Config = SimConfig

    def setup(self) -> None:
        cfg = self.config
        self.scheduler = EpisodeScheduler(cfg.seed_plan, cfg.seed_start, cfg.episodes, cfg.transitions)
        self.runs = 0
        if cfg.stepping == "realtime":
            self._setup_realtime()
            return
        self.streams = LockstepStreams(self.bus, cfg.robot)
        self.runner = LockstepRunner(self.streams, cfg.crowd_config(), cfg.worlds, self.scheduler, self.log, cfg.answer_timeout_s)
        self.requests: queue.SimpleQueue[RunRequest] = queue.SimpleQueue()
        if cfg.serve_requests:
            self.bus.subscribe(RunRequest, keys.stream(cfg.robot, RunRequest.STREAM), lambda r: self.requests.put(r.msg))

    def _wait_subscribers(self) -> bool:
        r, cfg = self.runner, self.config
        if not r.state_pub.wait_for_subscribers(cfg.start_timeout_s, self.stopping):
            if self.stopping.is_set():
                return False
            self.log.error("nobody subscribed to %s within %.0f s", keys.stream(cfg.robot, WorldsState.STREAM), cfg.start_timeout_s)
            return False
        if cfg.require_recorder and not r.trans_pub.wait_for_subscribers(cfg.start_timeout_s, self.stopping):
            self.log.error("no recorder on %s within %.0f s", keys.stream(cfg.robot, TransitionBatch.STREAM), cfg.start_timeout_s)
            return False
        return True

    def _setup_realtime(self) -> None:
        from adapters.sim.robot import SimRobot
        from contracts import EpisodeEvent
        from adapters.bus.robot_bridge import BridgeRates, RobotBridge

        cfg = self.config
        events = self.bus.publisher(EpisodeEvent, keys.stream(cfg.robot, EpisodeEvent.STREAM))

        def on_episode(event: str, episode: int, seed: int, outcome: str, t: float) -> None:
            self.bridge.set_episode(episode)
            events.publish(EpisodeEvent(stamp_ns=time.time_ns(), event=event, slot=0, episode=episode, seed=seed,
                                        outcome=outcome, steps=int(round(t / self.robot.cfg.dt)), time_s=t, metrics={}))

        self.robot = SimRobot(cfg.crowd_config(), self.scheduler.seed_of, LidarConfig(noise_std=cfg.lidar_noise_m, rate_hz=cfg.lidar_hz,
                                                                                       dropout=cfg.lidar_dropout),
                              on_episode=on_episode, speed=cfg.realtime_speed)
        self.bridge = RobotBridge(self.bus, self.robot, cfg.robot, BridgeRates(scan_hz=cfg.lidar_hz * cfg.realtime_speed))
        self.robot.warm_up()  # before the health token: ready means stepping at full rate

    def run(self) -> None:
        if self.config.stepping == "realtime":
            self.robot.start()
            try:
                self.bridge.run(self.stopping)
            finally:
                self.robot.stop()
            return
        if self.config.serve_requests:
            self._serve()
            return
        if not self._wait_subscribers():
            self.message = "no commander"
            self.stopping.wait()
            return
        self._run_once("budget reached")
        if not self.config.exit_when_done:
            self.stopping.wait()

    def _run_once(self, reason: str) -> None:
        r = self.runner
        r.start_all()
        t0 = time.perf_counter()
        while not self.stopping.is_set() and r.step(self.stopping):
            pass
        wall = time.perf_counter() - t0
        if self.stopping.is_set():
            return
        r.finish(reason)
        self.runs += 1
        self.message = f"run {r.run_id}: {r.finished_episodes} episodes, {r.transitions} transitions in {wall:.1f} s"
        self.log.info("%s (%.0f transitions/s)", self.message, r.transitions / max(wall, 1e-9))

    def _serve(self) -> None:
        cfg = self.config
        while not self.stopping.is_set():
            try:
                req = self.requests.get(timeout=0.2)
            except queue.Empty:
                continue
            if req.seed_plan == "custom" or req.seed_plan not in ("train", "test", "val"):
                sched = EpisodeScheduler("custom", req.seed_start, req.episodes)
            else:
                sched = EpisodeScheduler(req.seed_plan, None, req.episodes)
            lidar = None
            if req.lidar:
                # one scan per tick, at the state before the step
                lidar = LidarConfig(noise_std=cfg.lidar_noise_m, dropout=cfg.lidar_dropout)
            self.runner = LockstepRunner(self.streams, cfg.crowd_config(), min(req.worlds, cfg.worlds), sched, self.log,
                                         cfg.answer_timeout_s, run_id=req.run_id, lidar=lidar)
            self.log.info("run %s: %d %s episodes on %d worlds%s", req.run_id, req.episodes, req.seed_plan, min(req.worlds, cfg.worlds),
                          " with LiDAR scans" if req.lidar else "")
            self._run_once("request done")

    def detail(self) -> dict[str, float]:
        if self.config.stepping == "realtime" and hasattr(self, "robot"):
            return {"steps": float(self.robot.steps), "episode": float(self.robot.episode),
                    **self.bridge.counters(),
                    **{f"outcome/{k}": float(v) for k, v in self.robot.outcomes.items()}}
        r = getattr(self, "runner", None)
        if r is None:
            return {}
        return {"runs": float(self.runs), "tick": float(r.tick), "transitions": float(r.transitions), "episodes": float(r.finished_episodes),
                "active_worlds": float(r.active.sum()), "retries": float(r.retries), "stale_answers": float(r.stale_answers)}
