"""Observation encoders shared by the offline-RL networks.

The observation is the reference's joint state: one 13-feature row per
pedestrian, flattened to ``num_peds * feat`` (6 x 13 = 78).

* ``STEncoder`` is the reference's "ST" encoder (crowd_nav/offline/st.py):
  per-pedestrian embedding, one self-attention block with a feed-forward
  sub-layer (post-norm), then a mean over pedestrians, so the output does not
  depend on the order in which the pedestrians are listed.
* ``DeepSetsEncoder`` (Zaheer et al. 2017): one small MLP applied to every
  pedestrian's row, mean pooled, with the robot's own features appended. Also
  order-free, and several times cheaper than the attention block on a CPU; on
  the quick dataset it imitated the behaviour policy far better than the plain
  MLP in closed loop (docs/experiments.md, "What the policy needed").
* ``MLPEncoder`` is the plain-MLP alternative. With ``layers=0`` (the default)
  it is the identity, so a head MLP on top of it is exactly CORL's MLP on the
  raw observation.

Every network (actor, critic, value) builds its own encoder through
``make_encoder``; which networks share one is decided by the algorithms.

Absent pedestrians: a row of radius 0 (``splc_domain.control.PED_RADIUS_FEATURE``) is no pedestrian;
the observation builder writes such rows when it has fewer pedestrians than rows (the robot's
tracker). The two set encoders leave them out of their attention and pooling, so a policy sees a
set of any size up to ``num_peds``; with every row present they compute what they computed before,
to the bit.
"""
from __future__ import annotations

from typing import Any, Literal

import torch
import torch.nn.functional as F
from torch import nn

from splc_domain.control.observation import PED_RADIUS_FEATURE

EncoderKind = Literal["attention", "deepsets", "mlp"]
ENCODERS = ("attention", "deepsets", "mlp")
ROBOT_FEATURES = 6
"""Leading features of every row that describe the robot (dg, v_pref, theta, r, vx, vy)."""


class STEncoder(nn.Module):
    """Pedestrian-set encoder: (B, num_peds*feat) -> (B, width)."""

    def __init__(self, num_peds: int = 6, feat: int = 13, width: int = 128, heads: int = 4,
                 ffn: int = 512) -> None:
        super().__init__()
        if width % heads:
            raise ValueError(f"width {width} is not divisible by heads {heads}")
        self.num_peds, self.feat, self.width, self.heads = num_peds, feat, width, heads
        self.out_dim = width
        self.embed = nn.Linear(feat, width)
        # nn.MultiheadAttention only holds the parameters (fused in_proj and
        # out_proj, its usual init); forward() runs the same maths itself, see
        # _attend.
        self.attn = nn.MultiheadAttention(width, heads, batch_first=True)
        self.norm1 = nn.LayerNorm(width)
        # In-place ReLUs: the Linear before each needs only its input for backward.
        self.ffn = nn.Sequential(nn.Linear(width, ffn), nn.ReLU(inplace=True), nn.Linear(ffn, width))
        self.norm2 = nn.LayerNorm(width)

    # -- attention ---------------------------------------------------------
    def _attend(self, x: torch.Tensor) -> torch.Tensor:
        """Multi-head self-attention, numerically ``self.attn(x, x, x)[0]``.

        Written out because with only ``num_peds`` (6) tokens the library
        paths are a poor fit on CPU: the flash kernel of
        scaled_dot_product_attention, and autograd's bmm backward on the
        strided views it receives (a per-matrix fallback loop), cost several
        times the attention's arithmetic. ``_SmallAttention`` runs contiguous
        batched matmuls forward and backward instead. One fused QKV matmul as
        in the module.
        """
        b, p, w = x.shape
        h = self.heads
        d = w // h
        qkv = F.linear(x, self.attn.in_proj_weight, self.attn.in_proj_bias)
        qkv = qkv.view(b, p, 3, h, d).permute(2, 0, 3, 1, 4).reshape(3, b * h, p, d)
        out = _SmallAttention.apply(qkv[0], qkv[1], qkv[2], d ** -0.5)  # (B*H, P, D)
        return self.attn.out_proj(out.view(b, h, p, d).transpose(1, 2).reshape(b, p, w))

    def _attend_present(self, x: torch.Tensor, present: torch.Tensor) -> torch.Tensor:
        """Self-attention whose keys are the present rows only (a row with none present attends to all, and is
        pooled away anyway): the library kernel, slower than ``_attend`` but masked."""
        b, p, w = x.shape
        h, d = self.heads, w // self.heads
        qkv = F.linear(x, self.attn.in_proj_weight, self.attn.in_proj_bias).view(b, p, 3, h, d).permute(2, 0, 3, 1, 4)
        keys = present | ~present.any(dim=1, keepdim=True)
        out = F.scaled_dot_product_attention(qkv[0], qkv[1], qkv[2], attn_mask=keys[:, None, None, :])
        return self.attn.out_proj(out.transpose(1, 2).reshape(b, p, w))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        rows = obs.reshape(obs.shape[0], self.num_peds, self.feat)
        present = rows[:, :, PED_RADIUS_FEATURE] > 0
        x = F.relu_(self.embed(rows))
        if bool(present.all()):
            x = self.norm1(x + self._attend(x))
            x = self.norm2(x + self.ffn(x))
            # Mean pooling makes the code a function of the pedestrian *set*.
            return x.mean(dim=1)
        x = self.norm1(x + self._attend_present(x, present))
        x = self.norm2(x + self.ffn(x))
        return masked_mean(x, present)


class _SmallAttention(torch.autograd.Function):
    """softmax(q k^T * scale) v over (G, P, D) blocks, with a hand-written backward.

    Forward and backward are each a few contiguous torch.bmm calls; the
    softmax gradient is ds = a * (da - sum_j a da). Checked against
    torch.autograd.gradcheck and scaled_dot_product_attention in the tests.
    """

    @staticmethod
    def forward(ctx: Any, q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, scale: float) -> torch.Tensor:
        q, k, v = q.contiguous(), k.contiguous(), v.contiguous()
        # Softmax over the 6 keys written out: torch's kernel is ~3x slower on so short a last dim.
        s = torch.bmm(q, k.transpose(1, 2)).mul_(scale)
        a = (s - s.amax(dim=-1, keepdim=True)).exp_()
        a = a.div_(a.sum(dim=-1, keepdim=True))
        ctx.save_for_backward(q, k, v, a)
        ctx.scale = scale
        return torch.bmm(a, v)

    @staticmethod
    def backward(ctx: Any, grad_out: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, None]:
        q, k, v, a = ctx.saved_tensors
        g = grad_out.contiguous()
        da = torch.bmm(g, v.transpose(1, 2))
        dv = torch.bmm(a.transpose(1, 2), g)
        ds = a * (da - (a * da).sum(dim=-1, keepdim=True))
        ds.mul_(ctx.scale)
        return torch.bmm(ds, k), torch.bmm(ds.transpose(1, 2), q), dv, None


class DeepSetsEncoder(nn.Module):
    """(B, num_peds*feat) -> (B, width + robot features): mean over pedestrians of MLP(row), then the robot part."""

    def __init__(self, num_peds: int = 6, feat: int = 13, width: int = 128, layers: int = 2) -> None:
        super().__init__()
        if layers < 1:
            raise ValueError(f"deepsets encoder needs at least one layer, got {layers}")
        self.num_peds, self.feat = num_peds, feat
        mods: list[nn.Module] = []
        d = feat
        for _ in range(layers):
            mods += [nn.Linear(d, width), nn.ReLU(inplace=True)]
            d = width
        self.rows = nn.Sequential(*mods)
        self.out_dim = width + ROBOT_FEATURES

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        b = obs.shape[0]
        # The rows as one 2-D matrix: on a (B, P, F) input nn.Linear returns a view, and the in-place
        # ReLU on it makes autograd copy every gradient back (CopySlices); same numbers, ~5% of a step.
        rows = self.rows(obs.reshape(b * self.num_peds, self.feat)).view(b, self.num_peds, -1)
        present = obs.reshape(b, self.num_peds, self.feat)[:, :, PED_RADIUS_FEATURE] > 0
        pooled = rows.mean(dim=1) if bool(present.all()) else masked_mean(rows, present)
        return torch.cat([pooled, obs[:, :ROBOT_FEATURES]], dim=-1)


def masked_mean(x: torch.Tensor, present: torch.Tensor) -> torch.Tensor:
    """Mean over dim 1 of ``x`` (B, P, W) over the rows where ``present`` (B, P); zeros where none is."""
    m = present.to(x.dtype).unsqueeze(-1)
    return (x * m).sum(dim=1) / m.sum(dim=1).clamp(min=1.0)


class MLPEncoder(nn.Module):
    """Plain trunk: ``layers`` x (Linear + ReLU) of width ``hidden``; identity when layers=0."""

    def __init__(self, obs_dim: int, hidden: int = 256, layers: int = 0) -> None:
        super().__init__()
        mods: list[nn.Module] = []
        d = obs_dim
        for _ in range(layers):
            mods += [nn.Linear(d, hidden), nn.ReLU()]
            d = hidden
        self.net = nn.Sequential(*mods)
        self.out_dim = d

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs)


def make_encoder(kind: EncoderKind, obs_dim: int, *, num_peds: int = 6, feat: int = 13, width: int = 128,
                 heads: int = 4, ffn: int = 512, mlp_hidden: int = 256, mlp_layers: int = 0,
                 set_width: int = 128, set_layers: int = 2) -> nn.Module:
    """A fresh encoder of ``kind``; its ``out_dim`` attribute is the feature width."""
    if kind in ("attention", "deepsets") and num_peds * feat != obs_dim:
        raise ValueError(f"{kind} encoder needs obs_dim = num_peds*feat = {num_peds * feat}, got {obs_dim}")
    if kind == "attention":
        return STEncoder(num_peds, feat, width, heads, ffn)
    if kind == "deepsets":
        return DeepSetsEncoder(num_peds, feat, set_width, set_layers)
    if kind == "mlp":
        return MLPEncoder(obs_dim, mlp_hidden, mlp_layers)
    raise ValueError(f"unknown encoder kind {kind!r} (attention | deepsets | mlp)")
