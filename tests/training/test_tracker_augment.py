"""Training observations as the leg tracker gives them: rows dropped at the measured miss rate, track noise."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from adapters.learning.offline_rl.augment import TrackerAugment
from adapters.learning.offline_rl.registry import make_config
from adapters.learning.offline_rl.synthetic import TINY, random_dataset
from adapters.learning.offline_rl.train import train
from splc_domain.control import FEATURES, PED_RADIUS_FEATURE, observation_for_policy, present_rows
from splc_domain.tracking.perception_model import POSITION_RMSE_M, tracker_recall

pytestmark = pytest.mark.training


def _observations(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Observations of 6 pedestrians scattered 0.5-8 m around a robot, as the policy service builds them."""
    rng = np.random.default_rng(seed)
    out, peds_all = [], []
    for _ in range(n):
        r, a = rng.uniform(0.5, 8.0, 6), rng.uniform(-np.pi, np.pi, 6)
        peds = np.stack([r * np.cos(a), -4.0 + r * np.sin(a)], axis=1)
        out.append(observation_for_policy((0.0, -4.0), (0.0, 0.5), 0.0, (0.0, 4.0), peds, rng.normal(0, 0.5, (6, 2)),
                                          "holonomic", ped_radius=0.3))
        peds_all.append(peds)
    return np.stack(out), np.stack(peds_all)


def test_rows_are_kept_at_the_trackers_measured_rate_by_distance() -> None:
    obs, _ = _observations(4000)
    aug = TrackerAugment(seed=0).observations(torch.as_tensor(obs)).numpy()
    kept = present_rows(aug, 6)
    dist = obs.reshape(-1, 6, FEATURES)[:, :, 11]
    for lo, hi in ((0.5, 2.0), (3.5, 4.5), (5.0, 6.0), (6.5, 8.0)):
        m = (dist >= lo) & (dist < hi)
        assert kept[m].mean() == pytest.approx(tracker_recall(dist[m]).mean(), abs=0.03), (lo, hi)


def test_a_dropped_row_is_the_absent_row_the_robot_writes_and_kept_rows_carry_track_noise() -> None:
    obs, peds = _observations(400, seed=1)
    aug = TrackerAugment(seed=0).observations(torch.as_tensor(obs)).numpy()
    rows, before = aug.reshape(-1, 6, FEATURES), obs.reshape(-1, 6, FEATURES)
    i, j = np.argwhere(~present_rows(aug, 6))[0]
    # the robot's own builder with that pedestrian missing writes the same absent row
    fewer = observation_for_policy((0.0, -4.0), (0.0, 0.5), 0.0, (0.0, 4.0), np.zeros((0, 2)), np.zeros((0, 2)),
                                   "holonomic", ped_radius=0.3).reshape(6, FEATURES)[0]
    np.testing.assert_allclose(rows[i, j], fewer, atol=1e-5)
    kept = present_rows(aug, 6)
    err = np.linalg.norm(rows[:, :, 6:8] - before[:, :, 6:8], axis=-1)[kept]
    assert np.sqrt(np.mean(err ** 2)) == pytest.approx(POSITION_RMSE_M, rel=0.1)
    assert np.allclose(rows[kept][:, PED_RADIUS_FEATURE], 0.3)


def test_the_augmentation_is_seeded() -> None:
    obs = torch.as_tensor(_observations(50)[0])
    a, b = TrackerAugment(seed=4).observations(obs), TrackerAugment(seed=4).observations(obs)
    assert torch.equal(a, b) and not torch.equal(a, TrackerAugment(seed=5).observations(obs))


def test_training_on_tracker_observations_is_reproducible_and_differs_from_truth() -> None:
    arrays = random_dataset(512)
    rows = arrays["observations"].reshape(len(arrays["observations"]), 6, FEATURES)
    rows[:, :, 11] = np.abs(rows[:, :, 11]) * 3.0  # distances the drop model acts on
    cfg = make_config("iql", **TINY, encoder="deepsets", set_width=16, perception="tracker")
    a1, _ = train("iql", arrays, arrays["rewards"], cfg, steps=20, eval_every=0)
    a2, _ = train("iql", arrays, arrays["rewards"], cfg, steps=20, eval_every=0)
    plain, _ = train("iql", arrays, arrays["rewards"], make_config("iql", **TINY, encoder="deepsets", set_width=16),
                     steps=20, eval_every=0)
    p = [torch.cat([q.flatten() for q in a.actor.parameters()]) for a in (a1, a2, plain)]
    assert torch.equal(p[0], p[1]) and not torch.equal(p[0], p[2])


@pytest.mark.parametrize("algo", ["iql", "td3bc", "cql"])
def test_a_privileged_critic_learns_on_the_true_states_and_only_the_actor_on_the_trackers_view(algo: str) -> None:
    arrays = random_dataset(512)
    rows = arrays["observations"].reshape(len(arrays["observations"]), 6, FEATURES)
    rows[:, :, 11] = np.abs(rows[:, :, 11]) * 3.0
    kw = dict(**TINY, encoder="deepsets", set_width=16)
    if algo == "td3bc":
        kw["policy_freq"] = 1
    runs = {name: train(algo, arrays, arrays["rewards"], make_config(algo, **kw, **extra), steps=1, eval_every=0)[0]
            for name, extra in (("privileged", {"perception": "tracker", "privileged_critic": True}), ("plain", {}),
                                ("shared", {"perception": "tracker"}))}
    critic = {k: torch.cat([q.flatten() for q in a.qf.parameters()]) for k, a in runs.items()}
    actor = {k: torch.cat([q.flatten() for q in a.actor.parameters()]) for k, a in runs.items()}
    # One step: the privileged critic took the step the plain one took on the true states; the actor did not.
    if algo != "cql":  # CQL's critic penalty samples the actor's actions, which read the tracker's view
        assert torch.equal(critic["privileged"], critic["plain"])
    assert not torch.equal(critic["shared"], critic["plain"])
    assert not torch.equal(actor["privileged"], actor["plain"])


def test_a_degraded_sensor_draw_keeps_fewer_far_rows_and_adds_more_noise() -> None:
    # sensor_degradation 1: each sample's sensor uniform between the default (0) and the degraded one (1), so on
    # average halfway between the two measured models.
    from splc_domain.tracking.perception_model import (DEGRADED_POSITION_RMSE_M, DEGRADED_RECALL, RECALL,
                                                       RECALL_DISTANCE_M)

    np.testing.assert_allclose(tracker_recall(RECALL_DISTANCE_M, 1.0), DEGRADED_RECALL)
    np.testing.assert_allclose(tracker_recall(RECALL_DISTANCE_M, 0.5), (RECALL + DEGRADED_RECALL) / 2)
    obs, _ = _observations(4000)
    aug = TrackerAugment(seed=0, sensor_degradation=1.0).observations(torch.as_tensor(obs)).numpy()
    kept = present_rows(aug, 6)
    dist = obs.reshape(-1, 6, FEATURES)[:, :, 11]
    m = (dist >= 4.0) & (dist < 6.0)
    assert kept[m].mean() == pytest.approx(tracker_recall(dist[m], 0.5).mean(), abs=0.03)
    assert kept[m].mean() < tracker_recall(dist[m]).mean() - 0.02  # 0.035 fewer expected
    rows, before = aug.reshape(-1, 6, FEATURES), obs.reshape(-1, 6, FEATURES)
    err = np.linalg.norm(rows[:, :, 6:8] - before[:, :, 6:8], axis=-1)[kept]
    a, b = POSITION_RMSE_M, DEGRADED_POSITION_RMSE_M
    drawn_ms = a ** 2 + a * (b - a) + (b - a) ** 2 / 3  # E[(a + q (b - a))^2] for q ~ U(0, 1)
    assert np.sqrt(np.mean(err ** 2)) == pytest.approx(np.sqrt(drawn_ms), rel=0.1)
    with pytest.raises(ValueError, match="sensor_degradation"):
        TrackerAugment(seed=0, sensor_degradation=1.5)


def test_a_track_noise_scale_multiplies_the_track_errors_and_drops_no_more_rows() -> None:
    obs, _ = _observations(2000, seed=2)
    x = torch.as_tensor(obs)
    plain = TrackerAugment(seed=0).observations(x).numpy()
    assert np.array_equal(TrackerAugment(seed=0, track_noise_scale=1.0).observations(x).numpy(), plain)
    doubled = TrackerAugment(seed=0, track_noise_scale=2.0).observations(x).numpy()
    assert np.array_equal(present_rows(doubled, 6), present_rows(plain, 6))  # the same draws decide the misses
    kept = present_rows(doubled, 6)
    err = np.linalg.norm(doubled.reshape(-1, 6, FEATURES)[:, :, 6:8] - obs.reshape(-1, 6, FEATURES)[:, :, 6:8], axis=-1)[kept]
    assert np.sqrt(np.mean(err ** 2)) == pytest.approx(2 * POSITION_RMSE_M, rel=0.1)
    with pytest.raises(ValueError, match="track_noise_scale"):
        TrackerAugment(seed=0, track_noise_scale=-1.0)
    with pytest.raises(ValueError, match="track_noise_scale"):
        make_config("iql", perception="tracker", track_noise_scale=11.0)
