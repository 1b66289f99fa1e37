"""The emulator's episodes (episode mode): what a run asks for, and what each episode measured on ground truth.

An episode's outcome is the crowd world's own judgement of the followed robot
(:meth:`splc_domain.crowd.CrowdWorld.follow`); this module only keeps the
figures along the way and says what to publish. No I/O: the service turns the
records into ``EpisodeEvent`` / ``RunFinished`` contracts.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from splc_domain.crowd import Outcome, WorldStep


@dataclass(frozen=True)
class RunPlan:
    """``episodes`` episodes from ``seed_start`` (episode k: seed ``seed_start + k``), answered as ``run_id``."""

    run_id: str
    seed_start: int
    episodes: int

    def __post_init__(self) -> None:
        if self.episodes < 1 or self.seed_start < 0:
            raise ValueError(f"a run needs episodes >= 1 and seed_start >= 0, got {self.episodes} and {self.seed_start}")

    def seed(self, k: int) -> int:
        return self.seed_start + k


@dataclass(frozen=True)
class EpisodeRecord:
    """One start or end, as ``splc.EpisodeEvent`` carries it."""

    event: str
    """start or end."""
    episode: int
    """Index within the run, 0..episodes-1."""
    seed: int
    outcome: str
    """running (a start), success, collision or timeout."""
    steps: int
    time_s: float
    """World time, s: the episode's duration at its end."""
    metrics: dict[str, float] = field(default_factory=dict)


@dataclass
class EpisodeTally:
    """The figures of one episode under way."""

    episode: int
    seed: int
    commands_before: int = 0
    """Commands the base had received when the episode started."""
    over_limits_before: int = 0
    stepped_to_zero_before: int = 0
    min_separation_m: float = math.inf
    """Smallest gap between the robot's disc and a pedestrian's, swept over each world step (negative: overlap)."""
    path_length_m: float = 0.0
    danger_steps: int = 0

    def start(self) -> EpisodeRecord:
        return EpisodeRecord("start", self.episode, self.seed, "running", 0, 0.0)

    def add_step(self, result: WorldStep) -> None:
        self.min_separation_m = min(self.min_separation_m, result.dmin)
        self.danger_steps += int(result.danger)

    def add_path(self, metres: float) -> None:
        self.path_length_m += metres

    def end(self, result: WorldStep, steps: int, time_s: float, goal_distance_m: float, commands: int, over_limits: int,
            stepped_to_zero: int) -> EpisodeRecord:
        """The end record of an episode whose last world step was ``result`` (done); counters as of now."""
        if result.outcome == Outcome.RUNNING:
            raise ValueError("an episode ends on a step that is done")
        return EpisodeRecord("end", self.episode, self.seed, result.outcome.name.lower(), steps, time_s, {
            "min_separation_m": self.min_separation_m, "path_length_m": self.path_length_m,
            "goal_distance_m": goal_distance_m, "danger_steps": float(self.danger_steps),
            "commands": float(commands - self.commands_before),
            "commands_over_limits": float(over_limits - self.over_limits_before),
            "commands_stepped_to_zero": float(stepped_to_zero - self.stepped_to_zero_before)})


@dataclass(frozen=True)
class GoalRecord:
    """The navigation goal of the episode under way, in the odom frame, as ``splc.NavGoal`` carries it."""

    x: float
    y: float
    tolerance: float
    episode: int
    """Changes with every new episode (``NavGoal.episode``)."""
    since_s: float
    """Stamp of the episode's start (the base's reset), s: odometry older than this is the previous episode's."""
