"""Observation encoders shared by the offline-RL networks.

The observation is the reference's joint state: one 13-feature row per
pedestrian, flattened to ``num_peds * feat`` (6 x 13 = 78).

* ``STEncoder`` is the reference's "ST" encoder (crowd_nav/offline/st.py):
  per-pedestrian embedding, one self-attention block with a feed-forward
  sub-layer (post-norm), then a mean over pedestrians, so the output does not
  depend on the order in which the pedestrians are listed.
* ``MLPEncoder`` is the plain-MLP alternative. With ``layers=0`` (the default)
  it is the identity, so a head MLP on top of it is exactly CORL's MLP on the
  raw observation.

Every network (actor, critic, value) builds its own encoder through
``make_encoder``; which networks share one is decided by the algorithms.
"""
from __future__ import annotations

from typing import Literal

import torch
import torch.nn.functional as F
from torch import nn

EncoderKind = Literal["attention", "mlp"]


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
        self.ffn = nn.Sequential(nn.Linear(width, ffn), nn.ReLU(), nn.Linear(ffn, width))
        self.norm2 = nn.LayerNorm(width)

    # -- attention ---------------------------------------------------------
    def _attend(self, x: torch.Tensor) -> torch.Tensor:
        """Multi-head self-attention equal to ``self.attn(x, x, x)[0]``.

        Written out because nn.MultiheadAttention's training path re-checks
        and re-packs its arguments on every call; with only 6 tokens that
        Python overhead is a visible share of a step. One fused QKV matmul,
        scaled_dot_product_attention, the output projection.
        """
        b, p, w = x.shape
        h = self.heads
        qkv = F.linear(x, self.attn.in_proj_weight, self.attn.in_proj_bias)
        q, k, v = qkv.view(b, p, 3, h, w // h).permute(2, 0, 3, 1, 4).unbind(0)  # each (B, H, P, D)
        out = F.scaled_dot_product_attention(q, k, v)
        out = out.transpose(1, 2).reshape(b, p, w)
        return self.attn.out_proj(out)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        x = F.relu(self.embed(obs.view(obs.shape[0], self.num_peds, self.feat)))
        x = self.norm1(x + self._attend(x))
        x = self.norm2(x + self.ffn(x))
        # Mean pooling makes the code a function of the pedestrian *set*.
        return x.mean(dim=1)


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
                 heads: int = 4, ffn: int = 512, mlp_hidden: int = 256, mlp_layers: int = 0) -> nn.Module:
    """A fresh encoder of ``kind``; its ``out_dim`` attribute is the feature width."""
    if kind == "attention":
        if num_peds * feat != obs_dim:
            raise ValueError(f"attention encoder needs obs_dim = num_peds*feat = {num_peds * feat}, got {obs_dim}")
        return STEncoder(num_peds, feat, width, heads, ffn)
    if kind == "mlp":
        return MLPEncoder(obs_dim, mlp_hidden, mlp_layers)
    raise ValueError(f"unknown encoder kind {kind!r} (attention | mlp)")
