"""Pedestrian world positions recovered from robot-centric observations (services.report.figures)."""
from __future__ import annotations

import numpy as np
import pytest

from services.report.figures import episode_track, pedestrians_world
from splc_domain.crowd import CrowdWorld, get_profile

pytestmark = pytest.mark.unit


def test_hand_built_case() -> None:
    # robot (1, 1) heading for (1, 3): frame +x is world +y; a pedestrian at world (0, 1) is
    # 1 m to the robot's left, i.e. (px1, py1) = (0, 1) in the observation frame
    obs = np.zeros(13, dtype=np.float32)
    obs[6], obs[7] = 0.0, 1.0
    got = pedestrians_world(obs, np.array([1.0, 1.0]), np.array([1.0, 3.0]))
    assert got.shape == (1, 2)
    np.testing.assert_allclose(got[0], [0.0, 1.0], atol=1e-12)


def test_rejects_a_width_that_is_not_13_per_pedestrian() -> None:
    with pytest.raises(ValueError, match="multiple of 13"):
        pedestrians_world(np.zeros(14), np.zeros(2), np.ones(2))


def rollout(profile: str, seed: int, steps: int = 60) -> dict[str, np.ndarray]:
    """A real episode with a wandering action, as dataset-shaped float32 arrays plus the true ped positions."""
    world = CrowdWorld(get_profile(profile), seed)
    unicycle = world.config.kinematics == "unicycle"
    rows: dict[str, list[np.ndarray]] = {k: [] for k in ("observations", "next_observations", "robot_pos",
                                                          "next_robot_pos", "robot_goal", "outcome", "truth", "next_truth")}
    obs = world.observe()
    for k in range(steps):
        rows["observations"].append(obs)
        rows["robot_pos"].append(world.robot_position.copy())
        rows["robot_goal"].append(world.robot_goal.copy())
        rows["truth"].append(world.ped_positions.copy())
        action = (0.8, 0.6 * np.sin(k / 4)) if unicycle else (0.7 * np.cos(k / 6), 0.7 * np.sin(k / 6) + 0.3)
        res = world.step(action)
        obs = world.observe()
        rows["next_observations"].append(obs)
        rows["next_robot_pos"].append(world.robot_position.copy())
        rows["next_truth"].append(world.ped_positions.copy())
        rows["outcome"].append(np.int8(res.outcome))
        if res.done:
            break
    out = {k: np.asarray(v) for k, v in rows.items()}
    for k in ("observations", "next_observations", "robot_pos", "next_robot_pos", "robot_goal"):
        out[k] = out[k].astype(np.float32)  # as the dataset stores them
    n = out["outcome"].size
    out["episode"] = np.full(n, 7, dtype=np.int64)
    out["step"] = np.arange(n, dtype=np.int64)
    return out


@pytest.mark.parametrize("profile", ["reference", "paper"])
@pytest.mark.parametrize("seed", [0, 11, 1234])
def test_reconstruction_matches_the_real_world(profile: str, seed: int) -> None:
    r = rollout(profile, seed)
    got = pedestrians_world(r["observations"], r["robot_pos"], r["robot_goal"])
    assert got.shape == r["truth"].shape
    np.testing.assert_allclose(got, r["truth"], atol=1e-5)
    nxt = pedestrians_world(r["next_observations"], r["next_robot_pos"], r["robot_goal"])
    np.testing.assert_allclose(nxt, r["next_truth"], atol=1e-5)


@pytest.mark.parametrize("profile", ["reference", "paper"])
def test_reconstruction_in_every_direction(profile: str) -> None:
    """Hand-placed states whose robot-to-goal angle sweeps the whole circle, through +-pi."""
    world = CrowdWorld(get_profile(profile), 0)
    n = world.ped_positions.shape[0]
    rng = np.random.default_rng(42)
    for rot in np.linspace(-np.pi, np.pi, 25):
        robot = rng.uniform(-4, 4, 2)
        peds = rng.uniform(-6, 6, (n, 2))
        world.set_state(robot_pos=robot, robot_goal=robot + 3.0 * np.array([np.cos(rot), np.sin(rot)]),
                        ped_pos=peds, ped_goal=-peds, robot_theta=0.3)
        np.testing.assert_allclose(world.ped_positions, peds)
        got = pedestrians_world(world.observe(), world.robot_position.astype(np.float32),
                                world.robot_goal.astype(np.float32))
        np.testing.assert_allclose(got, peds, atol=1e-5)


def test_episode_track_has_every_state_and_names_the_available_episodes() -> None:
    r = rollout("reference", 5)
    dt = get_profile("reference").dt
    track = episode_track(r, 7, dt)
    n = r["outcome"].size
    assert track.steps == n and track.robot.shape == (n + 1, 2) and track.peds.shape == (n + 1, 6, 2)
    np.testing.assert_allclose(track.peds, np.concatenate([r["truth"], r["next_truth"][-1:]]), atol=1e-5)
    np.testing.assert_allclose(track.robot[-1], r["next_robot_pos"][-1])
    assert track.times[-1] == pytest.approx(n * dt)
    assert track.robot_radius == pytest.approx(0.3) and track.ped_radius == pytest.approx(0.3)
    with pytest.raises(ValueError, match=r"episode 3 is not in the dataset; available: 7\.\.7 \(1 episode\)"):
        episode_track(r, 3, dt)
