"""Writing a learned reward into every transition of an offline dataset, and scoring it.

    rewards = relabel(model, observations, actions, episode, step, window="sliding")

Windows never cross an episode boundary (episodes are the contiguous runs of ``episode``).

``window="sliding"`` (the Preference Transformer's dataset_utils practice): transition t gets
the window of ``length`` steps ending at t inside its episode. Near the episode start the
window is shorter; it is left-padded and masked, and its real steps carry the timesteps
0..k-1, so the first steps of an episode are seen exactly as a segment starting at the
episode start. r_t = r_hat at the last position (PT's label_mode "last": the per-step
prediction, not the weighted contribution). With a Markovian MLP this is just r(s_t, a_t).

``window="episode"`` (the reference's reward_from_preference): each whole episode is one
window (split into pieces of at most ``max_len`` steps, timesteps restarting at 0 per
piece), and r_t = the model's per-step contribution at position t: w_t r_hat_t for
"weighted_sum", tanh(w_t r_hat_t) for "mean_tanh" (the reference). Since sum_t w_t = 1 over
the window, these rewards scale like 1/T for a T-step episode, while training saw 15-step
segments: the reference keeps that mismatch, and so does this mode.

Ensembles: the member predictions are averaged. Optional normalisation (``normalise``): one of
``splc_domain.learning.normalise.NORMALISATIONS`` (none, the reference's; minmax; zscore; traj_range).

Speed: a one-layer post-norm PT takes an exact shortcut for sliding windows. Embeddings
and the encoder's key/value projections are linear in (LayerNorm(W s) + pe(j)), so each
transition's projections are computed once and shared by the L windows that contain it,
with the position term added per window; only the last action token's query, attention,
out-projection and FFN are computed per window. It matches the plain windowed forward to
float rounding (tested). Other models fall back to batched windows.
"""
from __future__ import annotations

import math
from typing import Literal

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from adapters.learning.reward_models import Ensemble, MLPReward, PreferenceTransformer
from splc_domain.learning.normalise import NORMALISATIONS, Normalise, normalise_rewards
from splc_domain.learning.windows import episode_pieces, episode_positions, sliding_windows

Window = Literal["sliding", "episode"]
FAST_CHUNK = 1024  # windows per pass of the one-layer shortcut; see _pt_sliding_fast


def _members(model: nn.Module) -> list[nn.Module]:
    return list(model.members) if isinstance(model, Ensemble) else [model]


def _fast_path_ok(m: nn.Module) -> bool:
    if not isinstance(m, PreferenceTransformer) or len(m.encoder) != 1:
        return False
    layer = m.encoder[0]
    return (not layer.norm_first and layer.activation is F.relu and layer.self_attn.in_proj_weight is not None
            and layer.self_attn.in_proj_bias is not None and layer.self_attn.batch_first)


def _pt_sliding_fast(pt: PreferenceTransformer, obs: Tensor, act: Tensor, pos: np.ndarray, length: int,
                     batch: int) -> Tensor:
    """Exact sliding-window r_hat(last) for a one-layer post-norm PT (see module docstring).

    Banded: the window slot o steps back from t reads row t - o of the per-transition
    key/value arrays, a contiguous slice, so no window is ever gathered or copied. Chunks
    of at most FAST_CHUNK windows bound the working set (a few MB at d = 256)."""
    layer = pt.encoder[0]
    mha = layer.self_attn
    d, heads = pt.embed_dim, pt.heads
    hd = d // heads
    dev = obs.device
    wq, wkv = mha.in_proj_weight[:d], mha.in_proj_weight[d:]
    bq, bkv = mha.in_proj_bias[:d], mha.in_proj_bias[d:]
    pe = pt.time_table[:length]
    pkv = pe @ wkv.T + bkv                                  # position part (+ bias) of keys|values
    pk, pv = pkv[:, :d].view(length, heads, hd), pkv[:, d:].view(length, heads, hd)
    pos_all = torch.as_tensor(pos, device=dev)
    offsets = torch.arange(length, device=dev)
    n = obs.shape[0]
    out = torch.empty(n, device=dev)
    halo, chunk = length - 1, min(batch, FAST_CHUNK)
    for c0 in range(0, n, chunk):
        c1 = min(n, c0 + chunk)
        b, h0 = c1 - c0, max(0, c0 - halo)
        front = halo - (c0 - h0)                            # zero rows standing in for t - o < 0
        es, ea = pt.obs_embed(obs[h0:c1]), pt.act_embed(act[h0:c1])
        skv = F.pad(es @ wkv.T, (0, 0, front, 0))           # row halo + i <-> transition c0 + i
        akv = F.pad(ea @ wkv.T, (0, 0, front, 0))
        k_t = torch.clamp(pos_all[c0:c1] + 1, max=length)   # real steps in each window
        ts = k_t[:, None] - 1 - offsets[None, :]            # timestep of slot o; < 0 = padding
        valid = ts >= 0
        ts = ts.clamp(min=0)
        x = ea[c0 - h0:] + pe[k_t - 1]                      # input of the last action token
        q = ((x @ wq.T + bq) / math.sqrt(hd)).view(b, heads, hd)
        scores = torch.empty(b, heads, 2 * length, device=dev)
        for o in range(length):
            rows = slice(halo - o, halo - o + b)
            scores[:, :, o] = (q * skv[rows, :d].view(b, heads, hd)).sum(-1)
            scores[:, :, length + o] = (q * akv[rows, :d].view(b, heads, hd)).sum(-1)
        ts_idx = ts[:, None, :].expand(b, heads, length)
        qp = torch.einsum("bhd,lhd->bhl", q, pk).gather(2, ts_idx)   # q . position key of slot o
        scores += torch.cat([qp, qp], dim=2)
        scores.masked_fill_(~torch.cat([valid, valid], dim=1)[:, None, :], float("-inf"))
        attn = scores.softmax(dim=-1)
        ctx = torch.zeros(b, heads, hd, device=dev)
        for o in range(length):
            rows = slice(halo - o, halo - o + b)
            ctx += attn[:, :, o, None] * skv[rows, d:].view(b, heads, hd)
            ctx += attn[:, :, length + o, None] * akv[rows, d:].view(b, heads, hd)
        slot_w = attn[:, :, :length] + attn[:, :, length:]            # both tokens of a slot share its position
        pos_w = torch.zeros(b, heads, length, device=dev).scatter_add_(2, ts_idx, slot_w)
        ctx += torch.einsum("bhp,phd->bhd", pos_w, pv)
        h = layer.norm1(x + mha.out_proj(ctx.reshape(b, d)))
        h = layer.norm2(h + layer.linear2(F.relu(layer.linear1(h))))
        out[c0:c1] = pt.reward(h).squeeze(-1)
    return out


def _sliding_generic(m: nn.Module, obs: Tensor, act: Tensor, pos: np.ndarray, length: int, batch: int) -> Tensor:
    n = obs.shape[0]
    out = torch.empty(n, device=obs.device)
    for c0 in range(0, n, batch):
        c1 = min(n, c0 + batch)
        index, ts, mask = sliding_windows(pos[c0:c1], length)
        idx = torch.as_tensor(index + c0, device=obs.device)
        mask_t = torch.as_tensor(mask, device=obs.device)
        out[c0:c1] = m.last_reward(obs[idx], act[idx], torch.as_tensor(ts, device=obs.device),
                                   None if bool(mask_t.all()) else mask_t)
    return out


def _episode_rewards(model: nn.Module, obs: Tensor, act: Tensor, pos: np.ndarray, run_start: np.ndarray,
                     max_len: int, batch_tokens: int) -> Tensor:
    """Per-step outputs over whole-episode pieces, grouped by exact piece length so every
    forward pass is unpadded (the same values as right-padding plus a mask)."""
    n = obs.shape[0]
    out = torch.empty(n, device=obs.device)
    starts, lengths = episode_pieces(pos, run_start, max_len)
    for t_len in np.unique(lengths):
        group = starts[lengths == t_len]
        per_pass = max(1, batch_tokens // int(t_len))
        offsets = np.arange(t_len)
        ts = torch.as_tensor(offsets, device=obs.device)
        for g0 in range(0, len(group), per_pass):
            idx = torch.as_tensor(group[g0:g0 + per_pass, None] + offsets[None, :], device=obs.device)
            r = model.step_rewards(obs[idx], act[idx], ts.expand(idx.shape[0], -1))
            out[idx.reshape(-1)] = r.reshape(-1)
    return out


def relabel(model: nn.Module, observations: np.ndarray, actions: np.ndarray, episode: np.ndarray,
            step: np.ndarray | None = None, window: Window = "sliding", length: int = 15, batch: int = 4096,
            device: str | torch.device = "cpu", normalise: Normalise = "none", scale: float = 1.0,
            max_len: int | None = None, fast: bool = True) -> np.ndarray:
    """(N,) float32 learned rewards for every transition (see the module docstring).

    ``length``: sliding window length (the query length, 15). ``batch``: windows per forward
    pass for sliding windows; episode mode uses batch * length transitions per pass.
    ``max_len``: episode-piece length (default: the model's max_len; 100 for an MLP).
    ``fast``: allow the exact one-layer PT shortcut (False forces plain windows).
    The model is moved to ``device`` (and stays there); its train/eval mode is restored."""
    obs_np = np.ascontiguousarray(observations, dtype=np.float32)
    act_np = np.ascontiguousarray(actions, dtype=np.float32)
    n = len(obs_np)
    if obs_np.ndim != 2 or act_np.ndim != 2 or len(act_np) != n or len(np.asarray(episode)) != n:
        raise ValueError("observations (N, D), actions (N, A) and episode (N,) must share N")
    if window not in ("sliding", "episode"):
        raise ValueError(f'window must be "sliding" or "episode", got {window!r}')
    if normalise not in NORMALISATIONS:
        raise ValueError(f"normalise must be one of {NORMALISATIONS}, got {normalise!r}")
    if length < 1 or batch < 1:
        raise ValueError("length and batch must be >= 1")
    pos, run_start = episode_positions(np.asarray(episode), None if step is None else np.asarray(step))
    members = _members(model)
    pt_lens = [m.max_len for m in members if isinstance(m, PreferenceTransformer)]
    if window == "sliding" and pt_lens and length > min(pt_lens):
        raise ValueError(f"length {length} exceeds the model's max_len {min(pt_lens)}")
    piece = max_len if max_len is not None else (min(pt_lens) if pt_lens else 100)
    if pt_lens and piece > min(pt_lens):
        raise ValueError(f"max_len {piece} exceeds the model's max_len {min(pt_lens)}")
    dev = torch.device(device)
    was = [m.training for m in members]
    model.to(dev).eval()
    try:
        with torch.inference_mode():
            obs = torch.from_numpy(obs_np).to(dev)
            act = torch.from_numpy(act_np).to(dev)
            if n == 0:
                total = torch.zeros(0, device=dev)
            elif window == "episode":
                total = _episode_rewards(model, obs, act, pos, run_start, piece, batch * length)
            else:
                total = torch.zeros(n, device=dev)
                for m in members:
                    if isinstance(m, MLPReward):
                        total += torch.cat([m.transition_reward(obs[i:i + batch * length], act[i:i + batch * length])
                                            for i in range(0, n, batch * length)])
                    elif fast and _fast_path_ok(m):
                        total += _pt_sliding_fast(m, obs, act, pos, length, batch)
                    else:
                        total += _sliding_generic(m, obs, act, pos, length, batch)
                total /= len(members)
            rewards = total.float().cpu().numpy()
    finally:
        for m, w in zip(members, was):
            m.train(w)
    return normalise_rewards(rewards, run_start, normalise, scale)


__all__ = ["relabel", "Window"]
