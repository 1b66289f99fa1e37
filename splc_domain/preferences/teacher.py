"""The simulated human-style annotator for the HPR baseline, and human-label parsing.

The HPR baseline (NaviSTAR) learns from a person's labels. Without people we
use a B-Pref scripted teacher (Lee et al., rll-research/BPref ``get_label``)
that scores each segment by a human-interpretable return, the HR reward of
:mod:`.handcrafted` summed over the segment, and makes human-like errors:

1. Equal: if |R0 - R1| < thr the label is (0.5, 0.5). As in B-Pref the test
   uses the plain (undiscounted) sums. ``thr`` is ``equal_threshold`` when
   given, else ``equal_fraction`` (default 0.1, B-Pref's eps_equal) times the
   mean |R| over the segments of the batch, the analogue of B-Pref's
   eps * mean episode return * H / T. Strict "<", so thr = 0 disables it.
2. Myopic: the scoring return weights step k of H by gamma^(H-1-k), so later
   steps count more (gamma = 1: plain sum; B-Pref's myopic teacher: 0.9).
3. Stochastic: P(sigma1 > sigma0) = sigmoid(beta * (R1 - R0)) and the label
   is Bernoulli (u < P, u uniform); beta = inf is the rational argmax, where
   a tie prefers segment 0 (B-Pref: 1 * (R0 < R1)).
4. Mistake: the label is flipped with probability eps (u' < eps); B-Pref
   uses "<=", which differs only when u' is exactly eps.
5. Equal labels override 3 and 4 (B-Pref sets them last).

Defaults: beta = 1, gamma = 1, eps = 0.1, equal on (fraction 0.1), the
"default suggestion" of algorithms.md 3b. Random draws: one ``rng.random(M)``
for the Bernoulli and one for the mistakes, always both and in that order
(also for beta = inf or eps = 0), so streams stay aligned across settings.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

__all__ = [
    "TeacherLabels",
    "TeacherParams",
    "equal_threshold",
    "load_human_labels",
    "myopic_weights",
    "segment_returns",
    "simulated_labels",
]


@dataclass(frozen=True, slots=True)
class TeacherParams:
    """Settings of the simulated annotator (see the module docstring).

    ``beta``: rationality, > 0 or ``math.inf`` (argmax). ``gamma``: myopia in
    (0, 1]. ``eps_mistake``: flip probability in [0, 1]. ``equal_threshold``:
    a fixed threshold (>= 0), or None to use ``equal_fraction`` (>= 0) times
    the mean absolute segment return of the batch.
    """

    beta: float = 1.0
    gamma: float = 1.0
    eps_mistake: float = 0.1
    equal_threshold: float | None = None
    equal_fraction: float = 0.1

    def __post_init__(self) -> None:
        if isinstance(self.beta, bool) or math.isnan(self.beta) or self.beta <= 0:
            raise ValueError(f"beta must be > 0 (math.inf for argmax), got {self.beta!r}")
        if not (0.0 < self.gamma <= 1.0):
            raise ValueError(f"gamma must lie in (0, 1], got {self.gamma!r}")
        if not (0.0 <= self.eps_mistake <= 1.0):
            raise ValueError(f"eps_mistake must lie in [0, 1], got {self.eps_mistake!r}")
        if self.equal_threshold is not None and not (math.isfinite(self.equal_threshold) and self.equal_threshold >= 0):
            raise ValueError(f"equal_threshold must be a finite number >= 0 or None, got {self.equal_threshold!r}")
        if not (math.isfinite(self.equal_fraction) and self.equal_fraction >= 0):
            raise ValueError(f"equal_fraction must be a finite number >= 0, got {self.equal_fraction!r}")

    @classmethod
    def oracle(cls) -> "TeacherParams":
        """B-Pref's oracle: argmax of the plain returns, no mistakes, no equal labels."""
        return cls(beta=math.inf, gamma=1.0, eps_mistake=0.0, equal_threshold=0.0)


def myopic_weights(horizon: int, gamma: float = 1.0) -> np.ndarray:
    """(H,) weights gamma^(H-1-k) for k = 0 .. H-1 (the last step weighs 1)."""
    if horizon < 1:
        raise ValueError("horizon must be >= 1")
    return gamma ** np.arange(horizon - 1, -1, -1, dtype=np.float64)


def segment_returns(rewards: object, gamma: float = 1.0) -> np.ndarray:
    """(M,) returns of (M, H) per-step segment rewards, weighted by :func:`myopic_weights`."""
    r = np.asarray(rewards, dtype=np.float64)
    if r.ndim != 2:
        raise ValueError(f"rewards must have shape (M, H), got {r.shape}")
    if r.shape[1] == 0:
        raise ValueError("segments must have at least one step")
    return r @ myopic_weights(r.shape[1], gamma)


def equal_threshold(returns: object, fraction: float = 0.1) -> float:
    """``fraction`` times the mean absolute return (0 for no returns)."""
    r = np.asarray(returns, dtype=np.float64).ravel()
    return float(fraction * np.abs(r).mean()) if r.size else 0.0


@dataclass(frozen=True, slots=True, eq=False)
class TeacherLabels:
    """Labels of M pairs.

    ``y`` (M, 2); ``preferred`` (M,) int8: 0, 1, or -1 for equal; ``returns0``
    / ``returns1`` the scoring (possibly myopic) returns; ``equal`` and
    ``flipped`` masks (a flip under an equal label is not counted);
    ``threshold`` the equal threshold used.
    """

    y: np.ndarray
    preferred: np.ndarray
    returns0: np.ndarray
    returns1: np.ndarray
    equal: np.ndarray
    flipped: np.ndarray
    threshold: float

    def __len__(self) -> int:
        return int(self.preferred.shape[0])


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))


def _ro(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def simulated_labels(rewards0: object, rewards1: object, rng: np.random.Generator,
                     params: TeacherParams = TeacherParams()) -> TeacherLabels:
    """Label M pairs from their per-step rewards (each (M, H), e.g. HR rewards
    gathered with ``segments.gather``); deterministic given ``rng``."""
    r0 = np.asarray(rewards0, dtype=np.float64)
    r1 = np.asarray(rewards1, dtype=np.float64)
    if r0.ndim != 2 or r0.shape != r1.shape:
        raise ValueError(f"rewards0 and rewards1 must both have shape (M, H), got {r0.shape} and {r1.shape}")
    if not (np.all(np.isfinite(r0)) and np.all(np.isfinite(r1))):
        raise ValueError("rewards must be finite")
    m = r0.shape[0]
    plain0, plain1 = r0.sum(axis=1), r1.sum(axis=1)
    thr = (params.equal_threshold if params.equal_threshold is not None
           else equal_threshold(np.concatenate([plain0, plain1]), params.equal_fraction))
    equal = np.abs(plain0 - plain1) < thr

    if r0.shape[1]:
        R0, R1 = segment_returns(r0, params.gamma), segment_returns(r1, params.gamma)
    else:
        R0, R1 = plain0, plain1
    u_choice = rng.random(m)
    u_mistake = rng.random(m)
    if math.isinf(params.beta):
        pref1 = R0 < R1
    else:
        pref1 = u_choice < _sigmoid(params.beta * (R1 - R0))
    flip = u_mistake < params.eps_mistake
    pref1 = pref1 ^ flip

    preferred = np.where(equal, -1, pref1.astype(np.int8)).astype(np.int8)
    y1 = np.where(equal, 0.5, pref1.astype(np.float64))
    y = np.stack([1.0 - y1, y1], axis=1) if m else np.zeros((0, 2))
    return TeacherLabels(_ro(y), _ro(preferred), _ro(R0), _ro(R1), _ro(equal), _ro(flip & ~equal), float(thr))


_EQUAL_WORDS = {"-1", "equal", "eq", "tie", "same"}


def _parse_one(value: object, allow_soft: bool) -> float:
    """P(segment 1 preferred) of one raw label."""
    if isinstance(value, bool | np.bool_):
        raise ValueError("booleans are ambiguous labels; use 0, 1 or -1")
    if isinstance(value, str):
        text = value.strip().lower()
        if text in _EQUAL_WORDS:
            return 0.5
        if text in ("0", "1"):
            return float(text)
        try:
            value = float(text)
        except ValueError:
            raise ValueError(f"unknown label {value!r}") from None
    if isinstance(value, numbers.Real):
        v = float(value)
        if v == -1.0:
            return 0.5
        if v in (0.0, 1.0):
            return v
        if allow_soft and math.isfinite(v) and 0.0 <= v <= 1.0:
            return v
        extra = " or a probability in [0, 1]" if allow_soft else ""
        raise ValueError(f"label must be 0, 1 or -1{extra}, got {value!r}")
    raise ValueError(f"unsupported label type {type(value).__name__}")


def load_human_labels(rows: Iterable[object], *, key: str = "label", allow_soft: bool = False,
                      expected: int | None = None) -> np.ndarray:
    """(M, 2) labels (y0, y1) from already-read rows of external labels.

    Uni-RLHF's convention: 0 means segment 0 (the left one) is better ->
    (1, 0); 1 means segment 1 is better -> (0, 1); -1 (or "equal", "tie") ->
    (0.5, 0.5). A row is the value itself (int, float, numpy scalar or
    string) or a mapping holding it under ``key``. ``allow_soft`` also accepts
    a probability p in [0, 1] that segment 1 is better -> (1 - p, p) (as
    NaviSTAR's float input). ``expected`` checks the number of rows. Errors
    name the offending row.
    """
    out: list[float] = []
    for i, row in enumerate(rows):
        value = row
        if isinstance(row, Mapping):
            if key not in row:
                raise ValueError(f"row {i}: no {key!r} field")
            value = row[key]
        try:
            out.append(_parse_one(value, allow_soft))
        except ValueError as e:
            raise ValueError(f"row {i}: {e}") from None
    if expected is not None and len(out) != expected:
        raise ValueError(f"expected {expected} labels, got {len(out)}")
    p = np.array(out, dtype=np.float64)
    return np.stack([1.0 - p, p], axis=1) if p.size else np.zeros((0, 2))
