"""Shared pieces: action bounds, the replay buffer, normalisation, target updates."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torch import nn

from adapters.learning.offline_rl.agent import ActionSpace, ObsNormalizer, soft_update
from adapters.learning.offline_rl.buffer import ReplayBuffer
from adapters.learning.offline_rl.config import action_bounds
from adapters.learning.offline_rl.encoders import DeepSetsEncoder
from adapters.learning.offline_rl.synthetic import random_dataset
from splc_domain.control.observation import PED_RADIUS_FEATURE

pytestmark = pytest.mark.unit


def test_action_bounds_per_kinematics() -> None:
    lo, hi = action_bounds("holonomic")
    assert lo.tolist() == [-1, -1] and hi.tolist() == [1, 1]
    lo, hi = action_bounds("unicycle")
    assert lo.tolist() == [0, -1] and hi.tolist() == [1, 1]
    with pytest.raises(ValueError):
        action_bounds("diff-drive")  # type: ignore[arg-type]


def test_action_space_maps_tanh_range_onto_the_box() -> None:
    hol = ActionSpace("holonomic")
    a = torch.rand(100, 2) * 2 - 1
    assert torch.equal(hol.to_unit(a), a) and torch.equal(hol.from_unit(a), a)  # exactly the identity
    uni = ActionSpace("unicycle")
    torch.testing.assert_close(uni.from_unit(torch.tensor([[-1.0, -1.0], [0.0, 0.0], [1.0, 1.0]])),
                               torch.tensor([[0.0, -1.0], [0.5, 0.0], [1.0, 1.0]]))
    x = torch.rand(50, 2) * torch.tensor([1.0, 2.0]) - torch.tensor([0.0, 1.0])
    torch.testing.assert_close(uni.from_unit(uni.to_unit(x)), x)
    assert torch.all(uni.from_unit(torch.full((3, 2), 5.0)) <= 1.0)  # clamped into the box


def test_replay_buffer_is_seeded_and_reads_memory_maps(tmp_path) -> None:
    arrays = random_dataset(300)
    np.save(tmp_path / "obs.npy", arrays["observations"])
    arrays["observations"] = np.load(tmp_path / "obs.npy", mmap_mode="r")
    a = ReplayBuffer(arrays, arrays["rewards"], seed=7).sample(32)
    b = ReplayBuffer(arrays, arrays["rewards"], seed=7).sample(32)
    c = ReplayBuffer(arrays, arrays["rewards"], seed=8).sample(32)
    assert torch.equal(a.obs, b.obs) and not torch.equal(a.obs, c.obs)
    assert a.obs.shape == (32, 78) and a.actions.shape == (32, 2) and a.rewards.shape == (32,)
    assert a.dones.dtype == torch.float32
    # rows stay aligned: the sampled reward is the reward of the sampled observation
    row = int(np.argmin(np.abs(arrays["observations"] - a.obs[0].numpy()).sum(1)))
    assert a.rewards[0].item() == pytest.approx(float(arrays["rewards"][row]))
    with pytest.raises(ValueError):
        ReplayBuffer(arrays, arrays["rewards"][:10])


def test_obs_normalizer_fit_matches_numpy_per_feature_over_present_rows() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(3.0, 2.0, size=(1000, 78)).astype(np.float32)
    x[:, PED_RADIUS_FEATURE::13] = 0.3  # every pedestrian's radius: the same, as in the simulator
    x[:100, 13:] = 0.0  # the first 100 observations see one pedestrian, the others' rows absent
    norm = ObsNormalizer(78, enabled=True)
    norm.fit(x, eps=1e-3, chunk=128)
    rows = x.reshape(-1, 13)
    rows = rows[rows[:, PED_RADIUS_FEATURE] > 0]
    want_mean, want_std = rows.mean(0), rows.std(0) + 1e-3
    want_mean[PED_RADIUS_FEATURE], want_std[PED_RADIUS_FEATURE] = 0.0, 1.0
    np.testing.assert_allclose(norm.mean.numpy(), np.tile(want_mean, 6), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(norm.std.numpy(), np.tile(want_std, 6), rtol=1e-5)
    off = ObsNormalizer(78, enabled=False)
    t = torch.as_tensor(x[:3])
    assert torch.equal(off(t), t)
    with pytest.raises(ValueError, match="no observation has a present pedestrian"):
        ObsNormalizer(78, enabled=True).fit(np.zeros((4, 78), np.float32))  # nothing to take statistics of
    with pytest.raises(ValueError, match="whole number"):
        ObsNormalizer(77, enabled=True)


def test_normalised_observations_keep_their_pedestrian_set() -> None:
    """A set encoder on normalised observations still sees which rows are pedestrians, in any order."""
    rng = np.random.default_rng(1)
    x = rng.normal(1.0, 2.0, size=(512, 78)).astype(np.float32)
    x[:, PED_RADIUS_FEATURE::13] = 0.3
    for k in range(1, 6):  # every row starts with the same robot features, as the observation builder writes them
        x[:, 13 * k:13 * k + 6] = x[:, :6]
    x[:8, 39:] = 0.0  # three pedestrians, three absent rows
    norm = ObsNormalizer(78, enabled=True)
    norm.fit(x)
    z = norm(torch.as_tensor(x[:16]))
    present = z.reshape(16, 6, 13)[:, :, PED_RADIUS_FEATURE] > 0
    assert present[8:].all() and present[:8, :3].all() and not present[:8, 3:].any()
    enc = DeepSetsEncoder()
    perm = torch.as_tensor(x[:16]).reshape(16, 6, 13)[:, [5, 2, 4, 0, 1, 3]].reshape(16, 78)
    torch.testing.assert_close(enc(norm(perm))[8:], enc(z)[8:])


def test_soft_update() -> None:
    src, tgt = nn.Linear(3, 2), nn.Linear(3, 2)
    expected = [(1 - 0.1) * t.detach().clone() + 0.1 * s.detach() for t, s in zip(tgt.parameters(), src.parameters())]
    soft_update(tgt, src, 0.1)
    for p, e in zip(tgt.parameters(), expected):
        torch.testing.assert_close(p.detach(), e)


def test_goal_frame_actions_are_rotated_in_and_out(tmp_path) -> None:
    """The buffer learns goal-frame actions; act() needs the bearing and answers in the world frame."""
    from adapters.learning.offline_rl.buffer import dataset_actions
    from adapters.learning.offline_rl.checkpoint import load_checkpoint, save_checkpoint
    from adapters.learning.offline_rl.synthetic import TINY, TRAINING_BEARING, random_dataset
    from adapters.learning.offline_rl.registry import make_agent, make_config

    arrays = random_dataset(64)
    goal_cfg = make_config("iql", **TINY)
    assert goal_cfg.action_frame == "goal" and goal_cfg.goal_frame
    rotated = dataset_actions(arrays, goal_cfg)
    # bearing +y: world (vx, vy) is (vy, -vx) in the goal frame
    np.testing.assert_allclose(rotated, np.stack([arrays["actions"][:, 1], -arrays["actions"][:, 0]], 1), atol=1e-6)
    world_cfg = make_config("iql", **TINY, action_frame="world")
    np.testing.assert_array_equal(dataset_actions(arrays, world_cfg), arrays["actions"])
    with pytest.raises(ValueError, match="robot_pos"):
        dataset_actions({k: v for k, v in arrays.items() if k != "robot_pos"}, goal_cfg)
    assert not make_config("iql", kinematics="unicycle").goal_frame  # (v, omega) needs no rotation

    agent = make_agent("iql", goal_cfg)
    obs = arrays["observations"][:8]
    with pytest.raises(ValueError, match="bearing"):
        agent.act(obs)
    up = agent.act(obs, bearing=TRAINING_BEARING)
    turned = agent.act(obs, bearing=TRAINING_BEARING + math.pi / 2)
    assert np.all(np.abs(up) <= 1.0) and np.all(np.abs(turned) <= 1.0)
    # same goal-frame output, world frame turned a quarter: (x, y) -> (-y, x) (up to the box clip)
    inside = np.all(np.abs(up) < 0.99, axis=1) & np.all(np.abs(turned) < 0.99, axis=1)
    np.testing.assert_allclose(turned[inside], np.stack([-up[inside, 1], up[inside, 0]], 1), atol=1e-5)
    with pytest.raises(ValueError, match="action_frame"):
        make_config("iql", action_frame="robot")

    # a checkpoint saved before the option existed acted in the world frame
    path = save_checkpoint(tmp_path / "old.pt", make_agent("iql", world_cfg))
    blob = torch.load(path, weights_only=True)
    del blob["config"]["action_frame"]
    torch.save(blob, path)
    assert load_checkpoint(path).cfg.action_frame == "world"
