"""Windows over an offline dataset's episodes: where each transition sits in its episode, the
sliding windows that end at each transition, and whole-episode pieces (numpy only).

Episodes are the contiguous runs of the ``episode`` column; no window crosses an episode boundary.
"""
from __future__ import annotations

import numpy as np


def episode_positions(episode: np.ndarray, step: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(position of each transition inside its episode run, run start index), both (N,) int64.

    Raises if an episode id appears in two separate runs (the dataset must be contiguous per
    episode) or, when ``step`` is given, if steps do not advance by 1 inside an episode."""
    ep = np.asarray(episode)
    n = len(ep)
    if ep.ndim != 1:
        raise ValueError(f"episode must be 1-D, got {ep.shape}")
    if n == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    starts = np.flatnonzero(np.r_[True, ep[1:] != ep[:-1]])
    if len(np.unique(ep[starts])) != len(starts):
        raise ValueError("episode ids are not contiguous: an episode appears in more than one run")
    run_start = np.repeat(starts, np.diff(np.r_[starts, n]))
    pos = np.arange(n, dtype=np.int64) - run_start
    if step is not None:
        st = np.asarray(step)
        if st.shape != (n,):
            raise ValueError(f"step must be ({n},), got {st.shape}")
        inner = pos[1:] > 0
        if np.any(np.diff(st.astype(np.int64))[inner] != 1):
            raise ValueError("step does not advance by 1 inside an episode")
    return pos, run_start.astype(np.int64)


def sliding_windows(pos: np.ndarray, length: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For windows ending at each t: (index (N, L), timesteps (N, L), mask (N, L)).

    Left-padded: real steps at the right end with timesteps 0..k-1, k = min(L, pos_t + 1);
    padded slots point at t itself (any valid row would do), timestep 0, mask False."""
    n = len(pos)
    t = np.arange(n, dtype=np.int64)[:, None]
    back = (length - 1 - np.arange(length, dtype=np.int64))[None, :]   # steps back from t
    k = np.minimum(length, pos + 1)[:, None]
    mask = back < k
    index = np.where(mask, t - back, t)
    timesteps = np.where(mask, k - 1 - back, 0)
    return index, timesteps, mask


def episode_pieces(pos: np.ndarray, run_start: np.ndarray, max_len: int) -> tuple[np.ndarray, np.ndarray]:
    """(start, length) of every piece: episodes cut into consecutive pieces of <= max_len."""
    n = len(pos)
    # every episode start has pos 0, so the next piece start also ends a piece at episode ends
    starts = np.flatnonzero(pos % max_len == 0)
    return starts, np.diff(np.r_[starts, n])
