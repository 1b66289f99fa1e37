"""``splc trial``'s pieces without processes: the emulator's episode figures, its goal, the report's arithmetic."""
from __future__ import annotations

import math

import pytest

from contracts import EpisodeEvent
from services.emulator.emulator import EmulatorSettings
from services.emulator.episodes import EpisodeTally, RunPlan
from services.jobs.trial import TrialSpec, report
from splc_domain.crowd import Outcome, WorldStep, get_profile

pytestmark = pytest.mark.unit


def _step(outcome: Outcome, dmin: float, danger: bool = False) -> WorldStep:
    return WorldStep(0.0, outcome, danger, dmin, outcome != Outcome.RUNNING)


def test_an_episode_keeps_its_smallest_gap_its_path_and_the_commands_it_received() -> None:
    t = EpisodeTally(episode=2, seed=1002, commands_before=100, over_limits_before=3, stepped_to_zero_before=1)
    assert t.start().event == "start" and t.start().outcome == "running"
    for d in (1.2, 0.4, 0.9):
        t.add_step(_step(Outcome.RUNNING, d, danger=d < 0.5))
        t.add_path(0.05)
    end = t.end(_step(Outcome.SUCCESS, 0.7), steps=4, time_s=1.0, goal_distance_m=0.2, commands=160, over_limits=3,
                stepped_to_zero=1)
    assert (end.event, end.episode, end.seed, end.outcome, end.steps) == ("end", 2, 1002, "success", 4)
    assert end.metrics["min_separation_m"] == 0.4 and end.metrics["path_length_m"] == pytest.approx(0.15)
    assert end.metrics["danger_steps"] == 1 and end.metrics["commands"] == 60 and end.metrics["commands_over_limits"] == 0
    with pytest.raises(ValueError):
        t.end(_step(Outcome.RUNNING, 0.7), 5, 1.25, 0.2, 160, 3, 1)
    with pytest.raises(ValueError):
        RunPlan("r", 1000, 0)
    assert RunPlan("r", 1000, 3).seed(2) == 1002


def test_the_goal_is_the_worlds_robot_goal_seen_from_the_start() -> None:
    s = EmulatorSettings()  # reference world: start (0, -4) facing +y, goal (0, 4)
    assert s.goal_odom == (8.0, 0.0) and s.goal_tolerance == 0.15
    s = EmulatorSettings(world=get_profile("reference", circle_radius=1.5))
    assert s.goal_odom == (3.0, 0.0)
    s = EmulatorSettings(origin=(1.0, 0.0, 0.0))  # facing +x from (1, 0): the goal (0, 4) is behind and to the left
    assert s.goal_odom == (-1.0, 4.0)


def _end(k: int, outcome: str, time_s: float, sep: float, over: int = 0) -> EpisodeEvent:
    return EpisodeEvent(stamp_ns=0, event="end", slot=0, episode=k, seed=1000 + k, outcome=outcome, steps=int(time_s / 0.25),
                        time_s=time_s, metrics={"min_separation_m": sep, "path_length_m": 2.0, "goal_distance_m": 0.2,
                                                "commands": 100.0, "commands_over_limits": float(over),
                                                "commands_stepped_to_zero": float(over)})


def test_the_report_rates_and_means() -> None:
    ends = [_end(0, "success", 10.0, 0.5), _end(1, "collision", 3.0, -0.1, over=2), _end(2, "success", 12.0, 0.3),
            _end(3, "timeout", 24.0, 1.0)]
    r = report(TrialSpec(episodes=4), "bridge", ends, {"p50": 6.0, "p99": 12.0, "max": 15.0}, {"scans": 50, "traced": 48}, 80.0)
    assert (r["success_rate"], r["collision_rate"], r["timeout_rate"]) == (0.5, 0.25, 0.25)
    assert r["mean_time_to_goal_s"] == 11.0 and r["min_separation_m"] == pytest.approx(0.425)
    assert (r["scan_to_cmd_ms_p50"], r["scan_to_cmd_ms_p99"], r["scans_traced"]) == (6.0, 12.0, 48)
    assert (r["commands"], r["commands_over_limits"]) == (400, 2) and len(r["episode_results"]) == 4
    none = report(TrialSpec(episodes=1), "bridge", [_end(0, "collision", 1.0, -0.2)],
                  {"p50": math.nan, "p99": math.nan, "max": math.nan}, {"scans": 0, "traced": 0}, 5.0)
    assert none["mean_time_to_goal_s"] is None and none["scan_to_cmd_ms_p99"] is None  # JSON null, not NaN


def test_a_checkpoint_meets_the_crowd_of_the_world_it_was_trained_for(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from adapters.bus import BusConfig
    from adapters.learning.offline_rl.checkpoint import save_checkpoint
    from adapters.learning.offline_rl.registry import make_agent, make_config
    from adapters.learning.offline_rl.synthetic import TINY
    from services.jobs.trial import _plan
    from services.launcher.profile import load_profile

    tb4 = get_profile("turtlebot4")
    cfg = make_config("iql", **TINY, encoder="deepsets", set_width=16, kinematics="unicycle", world_profile="turtlebot4",
                      obs_dim=tb4.obs_dim, num_peds=tb4.num_peds)
    path = save_checkpoint(tmp_path / "policy.pt", make_agent("iql", cfg))
    profile = load_profile("turtlebot-emulated", BusConfig())
    assert _plan(TrialSpec(policy=str(path)), profile).emulator.profile == "turtlebot4"
    asked = TrialSpec(policy=str(path), overrides={"emulator": {"profile": "reference"}})
    assert _plan(asked, profile).emulator.profile == "reference"  # what the user asks for wins
    assert _plan(TrialSpec(policy="goal"), profile).emulator.profile == "reference"  # the profile's own
