"""Preference Transformer, MLP reward and ensemble: shapes, masks, aggregation, the loss."""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from adapters.learning.reward_models import (Ensemble, MLPReward, PreferenceTransformer, architecture, build_model,
                                             encoder_layer_rows, softmax_ce)
from adapters.learning.reward_training import preference_loss

pytestmark = [pytest.mark.unit, pytest.mark.torch_threads(1)]


REPO = Path(__file__).resolve().parents[3]
OBS, ACT, L = 78, 2, 15


def tiny_pt(aggregation: str = "weighted_sum", layers: int = 1, seed: int = 0) -> PreferenceTransformer:
    torch.manual_seed(seed)
    return PreferenceTransformer(OBS, ACT, embed_dim=32, heads=4, layers=layers, dropout=0.1, max_len=40,
                                 aggregation=aggregation).eval()  # type: ignore[arg-type]


def batch(b: int = 5, length: int = L, seed: int = 1) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return (torch.randn(b, length, OBS, generator=g), torch.rand(b, length, ACT, generator=g) * 2 - 1,
            torch.arange(length).expand(b, length).clone())


def test_package_import_does_not_pull_torch() -> None:
    code = "import sys, adapters.learning as m; print('torch' in sys.modules, m.PreferenceQueries.__name__)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, check=True)
    assert out.stdout.split() == ["False", "PreferenceQueries"]


@pytest.mark.parametrize("aggregation", ["weighted_sum", "mean_tanh"])
def test_shapes_and_weights_sum_to_one(aggregation: str) -> None:
    model = tiny_pt(aggregation)
    score, r_hat, w = model(*batch())
    assert score.shape == (5,) and r_hat.shape == (5, L) and w.shape == (5, L)
    assert torch.all(w >= 0)
    torch.testing.assert_close(w.sum(dim=1), torch.ones(5))


def test_weighted_sum_score_is_sum_of_w_times_r() -> None:
    model = tiny_pt("weighted_sum")
    score, r_hat, w = model(*batch())
    torch.testing.assert_close(score, (w * r_hat).sum(dim=1))
    torch.testing.assert_close(model.step_rewards(*batch()).sum(dim=1), score)


def test_mean_tanh_score_is_reference_aggregation() -> None:
    model = tiny_pt("mean_tanh")
    score, r_hat, w = model(*batch())
    torch.testing.assert_close(score, torch.tanh(w * r_hat).mean(dim=1))


def test_causal_mask_later_tokens_do_not_change_earlier_readouts() -> None:
    model = tiny_pt(layers=2)
    obs, act, ts = batch()
    x = model.encode(obs, act, ts)
    obs2, act2 = obs.clone(), act.clone()
    obs2[:, 9] += 5.0          # s_10 and everything after may change ...
    act2[:, 12:] -= 1.0
    x2 = model.encode(obs2, act2, ts)
    torch.testing.assert_close(x2[:, :9], x[:, :9])          # ... read-outs at a_1..a_9 do not
    assert (x2[:, 9] - x[:, 9]).abs().max() > 1e-3
    # r_hat_t depends on x_t alone, so it inherits causality (w does not: it is unmasked)
    r_hat, r_hat2 = model(obs, act, ts)[1], model(obs2, act2, ts)[1]
    torch.testing.assert_close(r_hat2[:, :9], r_hat[:, :9])


def test_readout_matches_plain_encoder_layer_forward() -> None:
    model = tiny_pt()
    obs, act, ts = batch()
    tokens = model.tokens(obs, act, ts)
    causal = torch.triu(torch.ones(2 * L, 2 * L, dtype=torch.bool), diagonal=1)
    full = model.encoder[0](tokens, src_mask=causal)
    torch.testing.assert_close(model.encode(obs, act, ts), full[:, 1::2])
    rows = encoder_layer_rows(model.encoder[0], tokens, causal[-1:], slice(2 * L - 1, None))
    torch.testing.assert_close(rows[:, 0], full[:, -1])


@pytest.mark.parametrize("aggregation", ["weighted_sum", "mean_tanh"])
def test_left_padding_with_mask_equals_the_short_segment(aggregation: str) -> None:
    model = tiny_pt(aggregation, layers=2)
    obs, act, _ = batch()
    k = 6
    mask = torch.zeros(5, L, dtype=torch.bool)
    mask[:, L - k:] = True
    ts = torch.zeros(5, L, dtype=torch.long)
    ts[:, L - k:] = torch.arange(k)
    obs_pad = obs.clone()
    obs_pad[:, : L - k] = float("1e3")      # garbage in the padding must not matter
    s_pad, r_pad, w_pad = model(obs_pad, act, ts, mask)
    s, r, w = model(obs[:, L - k:], act[:, L - k:], torch.arange(k).expand(5, k))
    torch.testing.assert_close(s_pad, s)
    torch.testing.assert_close(r_pad[:, L - k:], r)
    torch.testing.assert_close(w_pad[:, L - k:], w)
    assert torch.all(w_pad[:, : L - k] == 0) and torch.all(r_pad[:, : L - k] == 0)
    torch.testing.assert_close(model.last_reward(obs_pad, act, ts, mask), r[:, -1])


def test_last_reward_is_r_hat_at_the_last_position() -> None:
    model = tiny_pt(layers=2)
    obs, act, ts = batch()
    torch.testing.assert_close(model.last_reward(obs, act, ts), model(obs, act, ts)[1][:, -1])


def test_timesteps_out_of_range_are_rejected() -> None:
    model = tiny_pt()
    obs, act, ts = batch()
    with pytest.raises(ValueError, match="timesteps"):
        model(obs, act, ts + 30)
    with pytest.raises(ValueError, match="obs must be"):
        model(obs[..., :10], act, ts)


def test_mlp_reward_sums_tanh_step_rewards() -> None:
    torch.manual_seed(0)
    mlp = MLPReward(OBS, ACT, hidden=16, layers=3)
    obs, act, ts = batch()
    score, r, w = mlp(obs, act, ts)
    assert r.shape == (5, L) and torch.all(r.abs() < 1) and torch.all(w == 1)
    torch.testing.assert_close(score, r.sum(dim=1))
    torch.testing.assert_close(r, mlp.transition_reward(obs, act))
    n_linear = sum(isinstance(m, torch.nn.Linear) for m in mlp.net)
    n_leaky = sum(isinstance(m, torch.nn.LeakyReLU) for m in mlp.net)
    assert (n_linear, n_leaky) == (4, 3)
    mask = torch.ones(5, L, dtype=torch.bool)
    mask[:, :4] = False
    torch.testing.assert_close(mlp(obs, act, ts, mask)[0], r[:, 4:].sum(dim=1))


def test_ensemble_averages_members_and_rebuilds_from_architecture() -> None:
    members = [tiny_pt(seed=s) for s in range(3)]
    ens = Ensemble(members).eval()
    obs, act, ts = batch()
    outs = [m(obs, act, ts) for m in members]
    for i, got in enumerate(ens(obs, act, ts)):
        torch.testing.assert_close(got, torch.stack([o[i] for o in outs]).mean(0))
    rebuilt = build_model(architecture(ens))
    assert isinstance(rebuilt, Ensemble) and len(rebuilt) == 3
    assert rebuilt.members[0].hparams == members[0].hparams


def test_loss_equals_hand_computed_soft_cross_entropy() -> None:
    s0, s1 = torch.tensor([1.0, -0.5]), torch.tensor([2.0, -0.5])
    y = torch.tensor([[0.3, 0.7], [0.9, 0.1]])
    p0 = math.exp(1.0) / (math.exp(1.0) + math.exp(2.0))
    first = -(0.3 * math.log(p0) + 0.7 * math.log(1 - p0))
    second = -(0.9 * math.log(0.5) + 0.1 * math.log(0.5))
    torch.testing.assert_close(softmax_ce(s0, s1, y), torch.tensor([first, second]))
    torch.testing.assert_close(preference_loss(s0, s1, y), torch.tensor((first + second) / 2))
    # zero-weight rows stay in the mean's denominator (reference convention)
    torch.testing.assert_close(preference_loss(s0, s1, y, torch.tensor([1.0, 0.0])), torch.tensor(first / 2))
