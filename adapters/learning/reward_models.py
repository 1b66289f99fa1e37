"""Learned reward models: the Preference Transformer (SPLC), an MLP reward (HPR/RPR) and an ensemble.

Every model maps a batch of segments to ``(score, r_hat, w)``:

    obs        (B, L, obs_dim) float     joint states s_1..s_L
    act        (B, L, act_dim) float     actions a_1..a_L
    timesteps  (B, L) int                position of each step inside its window, 0..max_len-1
    mask       (B, L) bool or None       True where the step is real; None = all real

    score      (B,)    the segment's return used in the Bradley-Terry model (eq. 7)
    r_hat      (B, L)  the per-step (non-Markovian for the PT) reward prediction, 0 at padding
    w          (B, L)  the importance weight of each step, 0 at padding

``step_rewards`` gives the per-step contributions whose aggregate is the score (what the
reference writes into the offline dataset when it relabels whole episodes).

Preference Transformer (Kim et al. 2023; SPLC Table II; the reference's PrefTransformer1):

* state and action embeddings: Linear + LayerNorm each; the same sinusoidal timestep
  embedding is added to both (the reference's choice; the original PT learns it).
* tokens interleaved s_1, a_1, s_2, a_2, ... so a_t sees s_1..s_t and a_1..a_{t-1}.
* causal ``nn.TransformerEncoderLayer`` stack (post-norm, ReLU, FFN 4d, dropout).
* the read-out x_t is the hidden state at the *action* token a_t, as in the reference
  (the original PT reads at the state token; reading at a_t lets r_hat_t depend on a_t,
  which the relabelled transition (s_t, a_t) needs).
* preference attention, one head and unmasked in time: q_t = W_q x_t, k_t = W_k x_t,
  r_hat_t = W_r x_t; A = softmax(q k^T / sqrt(d)) over keys; w_t = mean_i A[i, t], so
  sum_t w_t = 1. Score "weighted_sum": S = sum_t w_t r_hat_t (paper eq. 7, the original PT);
  "mean_tanh": S = mean_t tanh(w_t r_hat_t) (the reference code).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Literal

import torch
import torch.nn.functional as F
from torch import Tensor, nn

Aggregation = Literal["weighted_sum", "mean_tanh"]
AGGREGATIONS: tuple[str, ...] = ("weighted_sum", "mean_tanh")
Outputs = tuple[Tensor, Tensor, Tensor]


def sinusoidal_table(length: int, dim: int) -> Tensor:
    """(length, dim) table: [sin(p f_i), cos(p f_i)] with f_i = exp(-ln(1e4) i / (dim/2 - 1)).

    The reference's frequencies (i / 127 for dim 256), so a checkpoint's positions mean the
    same thing here and there."""
    if dim % 2 or dim < 4:
        raise ValueError(f"embed_dim must be even and >= 4, got {dim}")
    half = dim // 2
    freqs = torch.exp(-math.log(1e4) * torch.arange(half, dtype=torch.float64) / (half - 1))
    angles = torch.arange(length, dtype=torch.float64)[:, None] * freqs[None, :]
    return torch.cat([angles.sin(), angles.cos()], dim=1).to(torch.float32)


def _check_inputs(obs: Tensor, act: Tensor, timesteps: Tensor, mask: Tensor | None,
                  obs_dim: int, act_dim: int) -> None:
    if obs.dim() != 3 or obs.shape[-1] != obs_dim:
        raise ValueError(f"obs must be (B, L, {obs_dim}), got {tuple(obs.shape)}")
    b, length = obs.shape[:2]
    if act.shape != (b, length, act_dim):
        raise ValueError(f"act must be {(b, length, act_dim)}, got {tuple(act.shape)}")
    if timesteps.shape != (b, length):
        raise ValueError(f"timesteps must be {(b, length)}, got {tuple(timesteps.shape)}")
    if mask is not None and mask.shape != (b, length):
        raise ValueError(f"mask must be {(b, length)}, got {tuple(mask.shape)}")


def encoder_layer_rows(layer: nn.TransformerEncoderLayer, x: Tensor, attn_mask: Tensor,
                       rows: slice | None = None) -> Tensor:
    """``layer(x)`` computed only at the query positions ``rows`` (all when None).

    Mirrors ``nn.TransformerEncoderLayer.forward`` (its own submodules, post- or pre-norm),
    but the queries may be a subset of the tokens while keys and values stay complete.
    Nothing downstream reads the state tokens of the last layer, so computing only the
    action rows saves the out-projection and FFN for half of the tokens (~40 % of a
    one-layer step); relabelling asks for the single last row. ``attn_mask`` is a bool
    mask (True = blocked), (rows, T) or (B*heads, rows, T), already restricted to ``rows``.
    """
    q = x if rows is None else x[:, rows]
    if layer.norm_first:
        kv = layer.norm1(x)
        qn = kv if rows is None else kv[:, rows]
        sa = layer.self_attn(qn, kv, kv, attn_mask=attn_mask, need_weights=False)[0]
        h = q + layer.dropout1(sa)
        return h + layer.dropout2(layer.linear2(layer.dropout(layer.activation(layer.linear1(layer.norm2(h))))))
    sa = layer.self_attn(q, x, x, attn_mask=attn_mask, need_weights=False)[0]
    h = layer.norm1(q + layer.dropout1(sa))
    return layer.norm2(h + layer.dropout2(layer.linear2(layer.dropout(layer.activation(layer.linear1(h))))))


class PreferenceTransformer(nn.Module):
    """The SPLC reward model; see the module docstring for the architecture."""

    def __init__(self, obs_dim: int, act_dim: int, embed_dim: int = 256, heads: int = 4, layers: int = 1,
                 dropout: float = 0.1, max_len: int = 100, aggregation: Aggregation = "weighted_sum") -> None:
        super().__init__()
        if aggregation not in AGGREGATIONS:
            raise ValueError(f"aggregation must be one of {AGGREGATIONS}, got {aggregation!r}")
        if embed_dim % heads:
            raise ValueError(f"embed_dim {embed_dim} is not divisible by heads {heads}")
        if layers < 1 or max_len < 1:
            raise ValueError("layers and max_len must be >= 1")
        self.hparams: dict[str, Any] = dict(obs_dim=obs_dim, act_dim=act_dim, embed_dim=embed_dim, heads=heads,
                                            layers=layers, dropout=dropout, max_len=max_len, aggregation=aggregation)
        self.obs_dim, self.act_dim, self.embed_dim = obs_dim, act_dim, embed_dim
        self.heads, self.max_len, self.aggregation = heads, max_len, aggregation
        self.obs_embed = nn.Sequential(nn.Linear(obs_dim, embed_dim), nn.LayerNorm(embed_dim))
        self.act_embed = nn.Sequential(nn.Linear(act_dim, embed_dim), nn.LayerNorm(embed_dim))
        # Fixed, derived from the sizes: not part of the state_dict.
        self.register_buffer("time_table", sinusoidal_table(max_len, embed_dim), persistent=False)
        self.encoder = nn.ModuleList(
            nn.TransformerEncoderLayer(embed_dim, heads, dim_feedforward=4 * embed_dim, dropout=dropout,
                                       activation="relu", batch_first=True, norm_first=False)
            for _ in range(layers))
        self.query = nn.Linear(embed_dim, embed_dim)
        self.key = nn.Linear(embed_dim, embed_dim)
        self.reward = nn.Linear(embed_dim, 1)

    # -- pieces, public so that relabelling and tests can use them --------------------
    def tokens(self, obs: Tensor, act: Tensor, timesteps: Tensor) -> Tensor:
        """(B, 2L, d) interleaved embeddings s_1, a_1, s_2, a_2, ..."""
        if timesteps.numel() and (int(timesteps.min()) < 0 or int(timesteps.max()) >= self.max_len):
            raise ValueError(f"timesteps must lie in [0, {self.max_len})")
        pos = self.time_table[timesteps]
        s = self.obs_embed(obs) + pos
        a = self.act_embed(act) + pos
        return torch.stack([s, a], dim=2).flatten(1, 2)

    def _attn_mask(self, mask: Tensor | None, length: int, rows: slice, device: torch.device) -> Tensor:
        """Bool mask (True = blocked) for the encoder: causal, and padded keys blocked.

        A padded token may still see itself: a query row with every key blocked gives NaN,
        and NaN values would leak into real rows through 0 * NaN in the attention sum."""
        t = 2 * length
        idx = torch.arange(t, device=device)
        blocked = idx[None, :] > idx[:, None]
        if mask is None:
            return blocked[rows]
        valid = mask.repeat_interleave(2, dim=1)                      # (B, 2L) per token
        eye = idx[None, :] == idx[:, None]
        full = blocked[None] | (~valid[:, None, :] & ~eye[None])     # (B, 2L, 2L)
        return full[:, rows].repeat_interleave(self.heads, dim=0)     # (B*heads, rows, 2L)

    def encode(self, obs: Tensor, act: Tensor, timesteps: Tensor, mask: Tensor | None = None) -> Tensor:
        """(B, L, d) encoder outputs at the action tokens (the read-outs x_t)."""
        _check_inputs(obs, act, timesteps, mask, self.obs_dim, self.act_dim)
        length = obs.shape[1]
        if length > self.max_len:
            raise ValueError(f"segment length {length} exceeds max_len {self.max_len}")
        x = self.tokens(obs, act, timesteps)
        every, actions = slice(None), slice(1, None, 2)
        for i, layer in enumerate(self.encoder):
            rows = actions if i == len(self.encoder) - 1 else every
            x = encoder_layer_rows(layer, x, self._attn_mask(mask, length, rows, x.device), rows)
        return x

    def preference_attention(self, x: Tensor, mask: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """(r_hat, w), both (B, L), from the read-outs x (B, L, d)."""
        q, k = self.query(x), self.key(x)
        r_hat = self.reward(x).squeeze(-1)
        logits = q @ k.transpose(1, 2) / math.sqrt(self.embed_dim)   # (B, query i, key t)
        if mask is None:
            w = logits.softmax(dim=-1).mean(dim=1)
            return r_hat, w
        logits = logits.masked_fill(~mask[:, None, :], float("-inf"))
        # A padded query row would be all -inf; give it a harmless finite row, it is dropped below.
        logits = logits.masked_fill(~mask[:, :, None], 0.0)
        attn = logits.softmax(dim=-1) * mask[:, :, None]
        w = attn.sum(dim=1) / mask.sum(dim=1, keepdim=True).clamp(min=1)
        return r_hat * mask, w

    def combine(self, r_hat: Tensor, w: Tensor, mask: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """(score (B,), per-step contributions (B, L)) for the configured aggregation."""
        if self.aggregation == "weighted_sum":
            steps = w * r_hat
            return steps.sum(dim=1), steps
        steps = torch.tanh(w * r_hat)
        if mask is None:
            return steps.mean(dim=1), steps
        steps = steps * mask
        return steps.sum(dim=1) / mask.sum(dim=1).clamp(min=1), steps

    # -- the model interface ---------------------------------------------------------
    def forward(self, obs: Tensor, act: Tensor, timesteps: Tensor, mask: Tensor | None = None) -> Outputs:
        x = self.encode(obs, act, timesteps, mask)
        r_hat, w = self.preference_attention(x, mask)
        score, _ = self.combine(r_hat, w, mask)
        return score, r_hat, w

    def step_rewards(self, obs: Tensor, act: Tensor, timesteps: Tensor, mask: Tensor | None = None) -> Tensor:
        """(B, L) per-step contributions: w_t r_hat_t ("weighted_sum") or tanh(w_t r_hat_t)."""
        x = self.encode(obs, act, timesteps, mask)
        r_hat, w = self.preference_attention(x, mask)
        steps = self.combine(r_hat, w, mask)[1]
        return steps if mask is None else steps * mask

    def last_reward(self, obs: Tensor, act: Tensor, timesteps: Tensor, mask: Tensor | None = None) -> Tensor:
        """(B,) r_hat at the last position (the sliding-window relabel read-out).

        Only the last action token's row of the final layer is computed: with a causal
        encoder nothing else influences it, and the preference attention is not needed
        because r_hat_t is a function of x_t alone."""
        _check_inputs(obs, act, timesteps, mask, self.obs_dim, self.act_dim)
        length = obs.shape[1]
        x = self.tokens(obs, act, timesteps)
        every, last = slice(None), slice(2 * length - 1, None)
        for i, layer in enumerate(self.encoder):
            rows = last if i == len(self.encoder) - 1 else every
            x = encoder_layer_rows(layer, x, self._attn_mask(mask, length, rows, x.device), rows)
        return self.reward(x[:, -1]).squeeze(-1)


class MLPReward(nn.Module):
    """Markovian reward r(s, a) = tanh(MLP([s, a])), LeakyReLU hidden layers (HPR / RPR).

    Segment score = sum of r over the (real) steps, the PEBBLE/MCP convention; the weights
    w are therefore 1 at real steps."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: int = 256, layers: int = 3) -> None:
        super().__init__()
        if layers < 1 or hidden < 1:
            raise ValueError("hidden and layers must be >= 1")
        self.hparams: dict[str, Any] = dict(obs_dim=obs_dim, act_dim=act_dim, hidden=hidden, layers=layers)
        self.obs_dim, self.act_dim = obs_dim, act_dim
        mods: list[nn.Module] = []
        width = obs_dim + act_dim
        for _ in range(layers):
            mods += [nn.Linear(width, hidden), nn.LeakyReLU()]
            width = hidden
        mods += [nn.Linear(width, 1), nn.Tanh()]
        self.net = nn.Sequential(*mods)

    def transition_reward(self, obs: Tensor, act: Tensor) -> Tensor:
        """r(s, a) for any leading shape: (..., obs_dim), (..., act_dim) -> (...)."""
        return self.net(torch.cat([obs, act], dim=-1)).squeeze(-1)

    def forward(self, obs: Tensor, act: Tensor, timesteps: Tensor, mask: Tensor | None = None) -> Outputs:
        _check_inputs(obs, act, timesteps, mask, self.obs_dim, self.act_dim)
        r = self.transition_reward(obs, act)
        w = torch.ones_like(r) if mask is None else mask.to(r.dtype)
        r = r * w
        return r.sum(dim=1), r, w

    def step_rewards(self, obs: Tensor, act: Tensor, timesteps: Tensor, mask: Tensor | None = None) -> Tensor:
        return self.forward(obs, act, timesteps, mask)[1]

    def last_reward(self, obs: Tensor, act: Tensor, timesteps: Tensor, mask: Tensor | None = None) -> Tensor:
        return self.transition_reward(obs[:, -1], act[:, -1])


class Ensemble(nn.Module):
    """Members trained independently; every prediction is the mean over members."""

    def __init__(self, members: Sequence[nn.Module]) -> None:
        super().__init__()
        if not members:
            raise ValueError("an ensemble needs at least one member")
        self.members = nn.ModuleList(members)

    def __len__(self) -> int:
        return len(self.members)

    def forward(self, obs: Tensor, act: Tensor, timesteps: Tensor, mask: Tensor | None = None) -> Outputs:
        outs = [m(obs, act, timesteps, mask) for m in self.members]
        return tuple(torch.stack(o).mean(dim=0) for o in zip(*outs))  # type: ignore[return-value]

    def step_rewards(self, obs: Tensor, act: Tensor, timesteps: Tensor, mask: Tensor | None = None) -> Tensor:
        return torch.stack([m.step_rewards(obs, act, timesteps, mask) for m in self.members]).mean(dim=0)

    def last_reward(self, obs: Tensor, act: Tensor, timesteps: Tensor, mask: Tensor | None = None) -> Tensor:
        return torch.stack([m.last_reward(obs, act, timesteps, mask) for m in self.members]).mean(dim=0)


RewardModel = PreferenceTransformer | MLPReward | Ensemble
KINDS = {"pt": PreferenceTransformer, "mlp": MLPReward}


def kind_of(model: nn.Module) -> str:
    for name, cls in KINDS.items():
        if isinstance(model, cls):
            return name
    raise TypeError(f"not a reward model member: {type(model).__name__}")


def architecture(model: nn.Module) -> dict[str, Any]:
    """Plain-data description from which ``build_model`` rebuilds the same modules."""
    members = list(model.members) if isinstance(model, Ensemble) else [model]
    kinds = {kind_of(m) for m in members}
    hps = [m.hparams for m in members]
    if len(kinds) != 1 or any(h != hps[0] for h in hps):
        raise ValueError("ensemble members must share one architecture to be saved")
    return {"kind": kinds.pop(), "hparams": dict(hps[0]), "ensemble": len(members) if isinstance(model, Ensemble) else 0}


def build_model(arch: dict[str, Any]) -> nn.Module:
    """Inverse of ``architecture`` (``ensemble`` 0 = a bare member)."""
    cls = KINDS[arch["kind"]]
    n = int(arch["ensemble"])
    if n == 0:
        return cls(**arch["hparams"])
    return Ensemble([cls(**arch["hparams"]) for _ in range(n)])


def softmax_ce(score0: Tensor, score1: Tensor, y: Tensor) -> Tensor:
    """(B,) soft Bradley-Terry cross-entropy of eq. (8): -(y0 log P0 + y1 log P1),
    P = softmax([S0, S1]); y is (B, 2) with y0 = P(segment 0 preferred)."""
    logp = F.log_softmax(torch.stack([score0, score1], dim=1), dim=1)
    return -(y * logp).sum(dim=1)
