"""Relabelling an offline dataset with a learned reward, normalisation and reward AUC."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from splc_domain.learning.metrics import reward_auc
from adapters.learning.relabel import relabel
from splc_domain.learning.normalise import normalise_rewards
from splc_domain.learning.windows import episode_positions, sliding_windows
from adapters.learning.synthetic import synthetic_dataset
from adapters.learning.reward_models import Ensemble, MLPReward, PreferenceTransformer

pytestmark = [pytest.mark.unit, pytest.mark.torch_threads(1)]


OBS, ACT = 6, 2


def pt(seed: int = 0, aggregation: str = "weighted_sum", layers: int = 1, max_len: int = 40) -> PreferenceTransformer:
    torch.manual_seed(seed)
    return PreferenceTransformer(OBS, ACT, embed_dim=32, heads=4, layers=layers, max_len=max_len,
                                 aggregation=aggregation)  # type: ignore[arg-type]


def dataset(lengths: list[int], seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    n = sum(lengths)
    return {"observations": rng.standard_normal((n, OBS)).astype(np.float32),
            "actions": rng.uniform(-1, 1, (n, ACT)).astype(np.float32),
            "episode": np.repeat(np.arange(len(lengths)) + 7, lengths),
            "step": np.concatenate([np.arange(k) for k in lengths])}


def run(model: torch.nn.Module, d: dict[str, np.ndarray], **kw: object) -> np.ndarray:
    return relabel(model, d["observations"], d["actions"], d["episode"], d["step"], **kw)  # type: ignore[arg-type]


def test_sliding_windows_are_left_padded_inside_the_episode() -> None:
    pos, start = episode_positions(np.array([3, 3, 3, 5, 5]))
    assert pos.tolist() == [0, 1, 2, 0, 1] and start.tolist() == [0, 0, 0, 3, 3]
    index, ts, mask = sliding_windows(pos, 3)
    assert mask.tolist()[2] == [True, True, True] and mask.tolist()[3] == [False, False, True]
    assert index.tolist()[4][1:] == [3, 4] and ts.tolist()[4] == [0, 0, 1] and ts.tolist()[2] == [0, 1, 2]


@pytest.mark.parametrize("window", ["sliding", "episode"])
def test_shapes_and_dtype(window: str) -> None:
    d = dataset([20, 9, 33])
    r = run(Ensemble([pt(0), pt(1)]), d, window=window, length=15)
    assert r.shape == (62,) and r.dtype == np.float32 and np.all(np.isfinite(r))


@pytest.mark.parametrize("window", ["sliding", "episode"])
def test_windows_never_cross_episode_boundaries(window: str) -> None:
    d = dataset([20, 25, 12])
    base = run(pt(), d, window=window, length=15)
    changed = {k: v.copy() for k, v in d.items()}
    changed["observations"][:20] += 3.0          # all of episode A
    changed["actions"][:20] *= -1
    other = run(pt(), changed, window=window, length=15)
    np.testing.assert_array_equal(other[20:], base[20:])
    assert np.abs(other[:20] - base[:20]).max() > 1e-4
    later = {k: v.copy() for k, v in d.items()}
    later["observations"][20] += 3.0             # first step of episode B
    np.testing.assert_array_equal(run(pt(), later, window=window, length=15)[:20], base[:20])


def test_sliding_reward_depends_on_the_last_length_steps_only() -> None:
    d = dataset([40])
    base = run(pt(layers=2), d, length=5)
    changed = {k: v.copy() for k, v in d.items()}
    changed["observations"][10] += 2.0
    diff = np.abs(run(pt(layers=2), changed, length=5) - base) > 0
    assert np.flatnonzero(diff).tolist() == [10, 11, 12, 13, 14]


def test_sliding_reward_is_r_hat_at_the_window_end() -> None:
    d = dataset([12, 30])
    model = pt().eval()
    r = run(model, d, length=8)
    obs, act = torch.as_tensor(d["observations"]), torch.as_tensor(d["actions"])
    with torch.inference_mode():
        for t, (lo, k) in {20: (13, 8), 12: (12, 1), 16: (12, 5), 5: (0, 6)}.items():
            # an unpadded window of the k steps ending at t, timesteps 0..k-1
            want = model(obs[None, lo:t + 1], act[None, lo:t + 1], torch.arange(k)[None])[1][0, -1]
            assert abs(float(want) - r[t]) < 1e-5, t


@pytest.mark.parametrize("aggregation", ["weighted_sum", "mean_tanh"])
def test_one_layer_shortcut_equals_plain_windows(aggregation: str) -> None:
    d = dataset([3, 50, 17, 1, 30])
    model = Ensemble([pt(0, aggregation), pt(1, aggregation)])
    fast = run(model, d, length=15, batch=37)
    plain = run(model, d, length=15, batch=64, fast=False)
    np.testing.assert_allclose(fast, plain, atol=2e-5, rtol=1e-5)


@pytest.mark.parametrize("aggregation", ["weighted_sum", "mean_tanh"])
def test_episode_window_gives_per_step_contributions(aggregation: str) -> None:
    d = dataset([25, 7])
    model = pt(aggregation=aggregation, max_len=10).eval()
    r = run(model, d, window="episode")
    obs, act = torch.as_tensor(d["observations"]), torch.as_tensor(d["actions"])
    with torch.inference_mode():
        for lo, hi in [(0, 10), (10, 20), (20, 25), (25, 32)]:     # 25 steps > max_len 10: pieces of 10, 10, 5
            t = torch.arange(hi - lo)[None]
            np.testing.assert_allclose(r[lo:hi], model.step_rewards(obs[None, lo:hi], act[None, lo:hi], t)[0],
                                       atol=1e-6)
            if aggregation == "weighted_sum":      # sum_t w_t r_t over the window = its score
                assert abs(r[lo:hi].sum() - float(model(obs[None, lo:hi], act[None, lo:hi], t)[0])) < 1e-5


def test_mlp_relabel_is_markovian() -> None:
    torch.manual_seed(0)
    mlp = MLPReward(OBS, ACT, hidden=16)
    d = dataset([10, 10])
    with torch.inference_mode():
        want = mlp.transition_reward(torch.as_tensor(d["observations"]), torch.as_tensor(d["actions"])).numpy()
    np.testing.assert_allclose(run(mlp, d), want, atol=1e-6)
    np.testing.assert_allclose(run(mlp, d, window="episode"), want, atol=1e-6)


def test_relabel_restores_training_mode() -> None:
    model = pt().train()
    run(model, dataset([5]))
    assert model.training


def test_bad_inputs_are_rejected() -> None:
    d = dataset([5, 5])
    with pytest.raises(ValueError, match="contiguous"):
        relabel(pt(), d["observations"], d["actions"], np.array([0, 0, 1, 1, 0, 0, 2, 2, 2, 2]))
    with pytest.raises(ValueError, match="step"):
        relabel(pt(), d["observations"], d["actions"], d["episode"], d["step"][::-1].copy())
    with pytest.raises(ValueError, match="max_len"):
        run(pt(max_len=10), d, length=15)
    with pytest.raises(ValueError, match="normalise"):
        run(pt(), d, normalise="softmax")


def test_normalisations() -> None:
    rng = np.random.default_rng(0)
    r = rng.standard_normal(30)
    _, start = episode_positions(np.repeat([0, 1, 2], [10, 15, 5]))
    np.testing.assert_allclose(normalise_rewards(r, start, "none"), r.astype(np.float32))
    mm = normalise_rewards(r, start, "minmax")
    assert mm.min() == 0.0 and abs(mm.max() - 1.0) < 1e-6
    z = normalise_rewards(r, start, "zscore")
    assert abs(z.mean()) < 1e-5 and abs(z.std() - 1) < 1e-5
    tr = normalise_rewards(r, start, "traj_range", scale=1000.0)
    returns = np.array([tr[:10].sum(), tr[10:25].sum(), tr[25:].sum()])
    assert abs((returns.max() - returns.min()) - 1000.0) < 1e-2
    assert np.all(normalise_rewards(np.ones(4), start[:4], "minmax") == 0)
    d = dataset([8, 8])
    assert run(pt(), d, normalise="minmax").max() == pytest.approx(1.0)


def test_reward_auc_on_known_inputs() -> None:
    pos, neg = np.array([1, 1, 0, 0, 0], bool), np.array([0, 0, 1, 1, 0], bool)
    assert reward_auc(np.array([3.0, 4.0, 1.0, 2.0, 9.0]), pos, neg) == 1.0
    assert reward_auc(np.array([1.0, 2.0, 3.0, 4.0, 0.0]), pos, neg) == 0.0
    assert reward_auc(np.full(5, 0.7), pos, neg) == 0.5
    # pairs: 0.1 beats nothing, 0.4 beats 0.2, 0.35 beats 0.2 -> 2 / 6
    assert reward_auc(np.array([0.1, 0.4, 0.35, 0.8, 0.2]), np.array([1, 1, 1, 0, 0], bool),
                      np.array([0, 0, 0, 1, 1], bool)) == pytest.approx(1 / 3)
    # ties count one half: (1 > 0) + (2 = 2) / 2 + (2 > 0) -> 2.5 / 4
    assert reward_auc(np.array([1.0, 2.0, 2.0, 0.0]), np.array([1, 1, 0, 0], bool),
                      np.array([0, 0, 1, 1], bool)) == pytest.approx(0.625)
    rng = np.random.default_rng(1)
    x = rng.integers(0, 5, 200).astype(float)
    p = rng.random(200) < 0.4
    n = ~p
    brute = np.mean([(a > b) + 0.5 * (a == b) for a in x[p] for b in x[n]])
    assert reward_auc(x, p, n) == pytest.approx(brute)
    with pytest.raises(ValueError):
        reward_auc(x, p, p)


def test_bench_dataset_matches_the_splc_layout() -> None:
    d = synthetic_dataset(1000)
    pos, _ = episode_positions(d["episode"], d["step"])
    assert d["observations"].shape == (1000, 78) and d["actions"].shape == (1000, 2)
    assert np.array_equal(pos, d["step"]) and pos.max() <= 96
