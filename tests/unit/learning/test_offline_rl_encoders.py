"""Encoders and network pieces: shapes, permutation invariance, exactness of the hand-written parts."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import torch
import torch.nn.functional as F
from torch.distributions import Normal, TanhTransform, TransformedDistribution

from adapters.learning.offline_rl.encoders import DeepSetsEncoder, MLPEncoder, STEncoder, _SmallAttention, make_encoder
from adapters.learning.offline_rl.networks import QHead, TwinQ, gaussian_log_prob, tanh_gaussian_log_prob

pytestmark = pytest.mark.unit
REPO = Path(__file__).resolve().parents[3]


def test_st_encoder_shapes() -> None:
    enc = STEncoder()
    assert enc(torch.randn(5, 78)).shape == (5, 128)
    assert enc(torch.randn(1, 78)).shape == (1, 128)
    assert enc.out_dim == 128


def test_st_encoder_is_invariant_to_pedestrian_order() -> None:
    torch.manual_seed(0)
    enc = STEncoder()
    obs = torch.randn(7, 6, 13)
    perm = torch.tensor([3, 0, 5, 1, 4, 2])
    a = enc(obs.reshape(7, 78))
    b = enc(obs[:, perm].reshape(7, 78))
    torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-5)
    # ... but it does look at the pedestrians: changing one row changes the code
    obs2 = obs.clone()
    obs2[:, 0] += 1.0
    assert (enc(obs2.reshape(7, 78)) - a).abs().max() > 1e-3


def test_deepsets_encoder_is_order_free_and_keeps_the_robot_part() -> None:
    torch.manual_seed(0)
    enc = DeepSetsEncoder(width=32)
    assert enc.out_dim == 32 + 6
    obs = torch.randn(7, 6, 13)
    obs[:, :, :6] = obs[:, :1, :6]  # as in the observation: the robot's features repeat in every row
    perm = torch.tensor([3, 0, 5, 1, 4, 2])
    a = enc(obs.reshape(7, 78))
    assert a.shape == (7, 38)
    torch.testing.assert_close(a, enc(obs[:, perm].reshape(7, 78)), atol=1e-5, rtol=1e-5)
    # the robot part is row 0's first six features, passed through unchanged
    torch.testing.assert_close(a[:, 32:], obs[:, 0, :6])
    obs2 = obs.clone()
    obs2[:, 2, 6] += 1.0  # one pedestrian moves: the code changes
    assert (enc(obs2.reshape(7, 78)) - a).abs().max() > 1e-4
    with pytest.raises(ValueError, match="deepsets encoder needs obs_dim"):
        make_encoder("deepsets", 77)
    with pytest.raises(ValueError, match="at least one layer"):
        DeepSetsEncoder(layers=0)


def test_st_attention_equals_torch_multihead_attention_forward_and_backward() -> None:
    torch.manual_seed(1)
    enc = STEncoder()
    x = torch.randn(4, 6, 128, requires_grad=True)
    ours = enc._attend(x)
    ref = enc.attn(x, x, x, need_weights=False)[0]
    torch.testing.assert_close(ours, ref, atol=1e-5, rtol=1e-4)
    g = torch.randn_like(ours)
    gx_ours, gw_ours = torch.autograd.grad((ours * g).sum(), (x, enc.attn.in_proj_weight))
    gx_ref, gw_ref = torch.autograd.grad((ref * g).sum(), (x, enc.attn.in_proj_weight))
    torch.testing.assert_close(gx_ours, gx_ref, atol=1e-4, rtol=1e-3)
    torch.testing.assert_close(gw_ours, gw_ref, atol=1e-4, rtol=1e-3)


def test_small_attention_gradcheck() -> None:
    torch.manual_seed(2)
    q, k, v = (torch.randn(3, 6, 4, dtype=torch.float64, requires_grad=True) for _ in range(3))
    assert torch.autograd.gradcheck(lambda a, b, c: _SmallAttention.apply(a, b, c, 0.5), (q, k, v))


def test_mlp_encoder_identity_and_trunk() -> None:
    x = torch.randn(3, 78)
    ident = MLPEncoder(78)
    assert ident.out_dim == 78 and torch.equal(ident(x), x)
    trunk = MLPEncoder(78, hidden=64, layers=2)
    assert trunk(x).shape == (3, 64) and trunk.out_dim == 64


def test_make_encoder_kinds_and_errors() -> None:
    assert isinstance(make_encoder("attention", 78), STEncoder)
    assert isinstance(make_encoder("mlp", 78), MLPEncoder)
    with pytest.raises(ValueError):
        make_encoder("attention", 77)
    with pytest.raises(ValueError):
        make_encoder("cnn", 78)  # type: ignore[arg-type]


def test_split_q_head_equals_linear_on_concatenation() -> None:
    torch.manual_seed(3)
    head = QHead(16, 2, hidden=8, hidden_layers=2)
    z, a = torch.randn(5, 16), torch.randn(5, 2)
    w = torch.cat([head.w_obs, head.w_act], dim=1)
    expected = head.rest(F.linear(torch.cat([z, a], 1), w, head.bias)).squeeze(-1)
    torch.testing.assert_close(head(z, a), expected)
    # many actions per state against one code
    many = torch.randn(5, 7, 2)
    torch.testing.assert_close(head(z, many)[:, 3], head(z, many[:, 3]))


def test_layer_norm_q_head_is_bounded_far_from_the_data() -> None:
    """With layer_norm, |Q| stays under the bound the last layers' weights set, however large the action."""
    torch.manual_seed(5)
    plain, normed = QHead(16, 2, hidden=8), QHead(16, 2, hidden=8, layer_norm=True)
    normed.load_state_dict({k: v for k, v in plain.state_dict().items() if k in ("w_obs", "w_act", "bias")}, strict=False)
    z, a = torch.randn(5, 16), torch.randn(5, 2)
    ln, last = normed.rest[-2], normed.rest[-1]
    assert isinstance(ln, torch.nn.LayerNorm) and isinstance(last, torch.nn.Linear)
    # LayerNorm's output before its affine map has norm sqrt(hidden): Cauchy-Schwarz gives the bound.
    bound = (last.weight * ln.weight).norm() * 8 ** 0.5 + (last.weight * ln.bias).sum().abs() + last.bias.abs()
    far = normed(z, 1e4 * a).abs()
    assert bool((far <= bound * (1 + 1e-5)).all())
    assert bool((plain(z, 1e4 * a).abs() > bound).any())  # without it the same action runs away


def test_twin_q_shared_and_independent_encoders() -> None:
    shared = TwinQ(lambda: STEncoder(width=16, heads=2, ffn=32), 2, hidden=16, shared_encoder=True)
    apart = TwinQ(lambda: STEncoder(width=16, heads=2, ffn=32), 2, hidden=16, shared_encoder=False)
    assert len(shared.encoders) == 1 and len(apart.encoders) == 2
    z1, z2 = shared.encode(torch.randn(3, 78))
    assert z1 is z2


def test_log_densities_match_torch_distributions() -> None:
    torch.manual_seed(4)
    mean, log_std = torch.randn(6, 2), torch.randn(6, 2) * 0.3
    x = torch.randn(6, 2)
    torch.testing.assert_close(gaussian_log_prob(x, mean, log_std), Normal(mean, log_std.exp()).log_prob(x).sum(-1))
    eps = torch.randn(6, 2)
    u = mean + log_std.exp() * eps
    dist = TransformedDistribution(Normal(mean, log_std.exp()), TanhTransform(cache_size=1))
    torch.testing.assert_close(tanh_gaussian_log_prob(u, eps, log_std), dist.log_prob(torch.tanh(u)).sum(-1),
                               atol=1e-4, rtol=1e-4)


def test_package_import_does_not_pull_torch() -> None:
    code = "import sys, adapters.learning.offline_rl as m; m.__all__; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, check=True)
    assert out.stdout.strip() == "False"
