"""The social preference feedback mechanism: preference labels from segment features.

A label is y = (y0, y1) with y0 + y1 = 1, where y0 is the weight on "segment 0
is preferred" (the first column of the paper's y and of the reference's
(y, 1 - y)). The criteria are applied lexicographically: collision occurrence,
then goal progress; risk exposure shifts the label by the preference risk

    a = w * tanh((mu0 - mu1) / (mu_max - mu_min)),   w = 0.1,

so y = (b - a, 1 - b + a) for a base label (b, 1 - b). More danger in segment
0 makes a > 0 and lowers y0. If mu_max = mu_min, a = 0 (a guard the
reference lacks).

Paper (default) vs reference code
---------------------------------

=====================  ==================================  ======================================
choice                 paper (``PreferenceRules.paper()``)  reference (``PreferenceRules.reference()``)
=====================  ==================================  ======================================
one segment collided   (0.9, 0.1) / (0.1, 0.9), no risk    (0.9 - a, 0.1 + a) / (0.1 - a, 0.9 + a)
both collided          go on to goal progress (eta)        rank by final goal distance: smaller is
                                                           better, (0.7-a, 0.3+a) / (0.3-a, 0.7+a),
                                                           tie (0.5-a, 0.5+a)
neither collided       eta0 > eta1: (0.7 - a, 0.3 + a)     same
                       eta0 < eta1: (0.3 - a, 0.7 + a)
                       tie: (0.5 - a, 0.5 + a)
eta window             before step 1 to after step L        after step 1 to after step L
                       (``progress``)                       (``progress_after_first``, L-1 steps)
mu_min, mu_max         min / max of mu over the             sorted 2N values v: v[int(0.05 * 2N)],
                       segments given (both sides of        v[int(0.95 * 2N)] (``risk.py``); Python
                       every pair)                          float products, as the reference
mu_max = mu_min        a = 0 (guard)                        a = 0 (the reference would raise
                                                            ZeroDivisionError)
tie test               exact: eta0 == eta1                  exact (the same ``tie_tol``, default 0)
danger indicator       raw flag (clearance < 0.2 m)         env ``Danger`` info: see
                                                            ``segments.reference_danger``
=====================  ==================================  ======================================

mu = D / L, the fraction of danger steps (paper); the reference uses the
count D. With equal segment lengths the two give the same a (difference over
range), so this module always works with mu. ``tie_tol`` > 0 treats
|q0 - q1| <= tie_tol as a tie, where q is eta or (for the reference
both-collided rule) the final goal distance.

The branch that fired is reported: ``COLLISION`` (exactly one segment
collided), ``PROGRESS`` (eta decided), ``FINAL_DISTANCE`` (both collided,
reference rule, final distance decided) or ``NEUTRAL`` (the deciding
comparison tied); ``both_collided`` says which pairs had two collisions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from .segments import SegmentFeatures, SegmentSummary

__all__ = [
    "Branch",
    "Label",
    "LabelStatistics",
    "Labels",
    "PreferenceRules",
    "RiskScale",
    "label_pair",
    "label_pairs",
    "label_statistics",
    "risk_scale",
]

BOTH_COLLIDED_RULES = ("progress", "final_distance")
RISK_SCALE_RULES = ("minmax", "percentile")
PROGRESS_WINDOWS = ("before_first", "after_first")


class Branch(IntEnum):
    """Which criterion decided a label."""

    COLLISION = 0
    PROGRESS = 1
    FINAL_DISTANCE = 2
    NEUTRAL = 3


def _unit(name: str, v: float, lo: float, hi: float) -> None:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or not lo <= v <= hi:
        raise ValueError(f"{name} must be a number in [{lo}, {hi}], got {v!r}")


@dataclass(frozen=True, slots=True)
class PreferenceRules:
    """Labelling rules; the defaults are the paper's (see the module docstring).

    collision_label
        y0 when only segment 1 collided (segment 0 gets 1 - it when only
        segment 0 collided). Paper and reference: 0.9.
    progress_label
        y0 before risk when segment 0 wins on goal progress (or final
        distance). Paper and reference: 0.7.
    risk_weight
        w in a = w * tanh(...). Paper and reference: 0.1.
    risk_on_collision
        Apply a to the collision labels too (reference: True).
    both_collided
        "progress": a pair of two collided segments goes on to goal progress
        (paper, Algorithm 1's "else" branch); "final_distance": rank it by
        the final goal distance (reference).
    progress_window
        "before_first": eta from before the first step to after the last
        (``SegmentFeatures.progress``); "after_first": from after the first
        step (``progress_after_first``, reference).
    risk_scale
        "minmax": mu_min, mu_max = min, max over the segments (paper);
        "percentile": the reference's order statistics at
        int(percentile_low * n), int(percentile_high * n) of the n sorted values.
    tie_tol
        |q0 - q1| <= tie_tol is a tie; 0.0 (default) is the exact comparison
        of the paper and the reference.
    """

    collision_label: float = 0.9
    progress_label: float = 0.7
    risk_weight: float = 0.1
    risk_on_collision: bool = False
    both_collided: str = "progress"
    progress_window: str = "before_first"
    risk_scale: str = "minmax"
    percentile_low: float = 0.05
    percentile_high: float = 0.95
    tie_tol: float = 0.0

    def __post_init__(self) -> None:
        _unit("collision_label", self.collision_label, 0.5, 1.0)
        _unit("progress_label", self.progress_label, 0.5, 1.0)
        _unit("risk_weight", self.risk_weight, 0.0, 0.5)
        _unit("percentile_low", self.percentile_low, 0.0, 1.0)
        _unit("percentile_high", self.percentile_high, 0.0, 1.0)
        if self.percentile_low > self.percentile_high:
            raise ValueError("percentile_low must not exceed percentile_high")
        if isinstance(self.tie_tol, bool) or not math.isfinite(self.tie_tol) or self.tie_tol < 0:
            raise ValueError(f"tie_tol must be a finite number >= 0, got {self.tie_tol!r}")
        if self.both_collided not in BOTH_COLLIDED_RULES:
            raise ValueError(f"both_collided must be one of {BOTH_COLLIDED_RULES}, got {self.both_collided!r}")
        if self.risk_scale not in RISK_SCALE_RULES:
            raise ValueError(f"risk_scale must be one of {RISK_SCALE_RULES}, got {self.risk_scale!r}")
        if self.progress_window not in PROGRESS_WINDOWS:
            raise ValueError(f"progress_window must be one of {PROGRESS_WINDOWS}, got {self.progress_window!r}")
        # |a| < risk_weight, so every label lies in [0, 1] when base + w <= 1.
        bases = [self.progress_label] + ([self.collision_label] if self.risk_on_collision else [])
        if max(bases) + self.risk_weight > 1.0 + 1e-12:
            raise ValueError("labels could leave [0, 1]: need max(base label) + risk_weight <= 1")

    @classmethod
    def paper(cls) -> "PreferenceRules":
        """The paper's rules (same as the defaults)."""
        return cls()

    @classmethod
    def reference(cls) -> "PreferenceRules":
        """The reference code's rules (``mechanism.py`` + ``risk.py``, commit e4ecc09)."""
        return cls(risk_on_collision=True, both_collided="final_distance", progress_window="after_first",
                   risk_scale="percentile")


@dataclass(frozen=True, slots=True)
class RiskScale:
    """mu_min and mu_max of the preference risk (in units of mu = D / L)."""

    mu_min: float
    mu_max: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.mu_min) and math.isfinite(self.mu_max)) or self.mu_min > self.mu_max:
            raise ValueError(f"need finite mu_min <= mu_max, got {self.mu_min}, {self.mu_max}")

    @property
    def span(self) -> float:
        return self.mu_max - self.mu_min

    def alpha(self, mu0: np.ndarray | float, mu1: np.ndarray | float, weight: float = 0.1) -> np.ndarray:
        """a = weight * tanh((mu0 - mu1) / span), and 0 when span = 0."""
        d = np.asarray(mu0, dtype=np.float64) - np.asarray(mu1, dtype=np.float64)
        if self.span <= 0.0:
            return np.zeros_like(d)
        return weight * np.tanh(d / self.span)


def risk_scale(risk_values: object, rules: PreferenceRules = PreferenceRules()) -> RiskScale:
    """mu_min and mu_max from the risk values of the labelled segments.

    Pass every segment's mu (both sides of every pair: 2N values), e.g.
    ``np.concatenate([f0.risk, f1.risk])``. "minmax" takes the min and max;
    "percentile" sorts the n values v and takes v[int(p_low * n)] and
    v[int(p_high * n)] (indices clipped to n - 1), as the reference does.
    """
    v = np.asarray(risk_values, dtype=np.float64).ravel()
    if v.shape[0] == 0:
        raise ValueError("need at least one risk value")
    if not np.all(np.isfinite(v)):
        raise ValueError("risk values must be finite")
    if rules.risk_scale == "minmax":
        return RiskScale(float(v.min()), float(v.max()))
    s = np.sort(v)
    n = s.shape[0]
    lo = min(int(rules.percentile_low * n), n - 1)
    hi = min(int(rules.percentile_high * n), n - 1)
    return RiskScale(float(s[lo]), float(s[hi]))


@dataclass(frozen=True, slots=True)
class Label:
    """One preference label: y0 + y1 = 1, the branch that fired and the applied a."""

    y0: float
    y1: float
    branch: Branch
    alpha: float
    both_collided: bool = False

    @property
    def y(self) -> tuple[float, float]:
        return (self.y0, self.y1)


@dataclass(frozen=True, slots=True, eq=False)
class Labels:
    """M labels as arrays: ``y`` (M, 2), ``branch`` (M,) int8 codes of
    :class:`Branch`, ``alpha`` (M,) the applied a, ``both_collided`` (M,)."""

    y: np.ndarray
    branch: np.ndarray
    alpha: np.ndarray
    both_collided: np.ndarray

    def __len__(self) -> int:
        return int(self.branch.shape[0])

    def __getitem__(self, i: int) -> Label:
        return Label(float(self.y[i, 0]), float(self.y[i, 1]), Branch(int(self.branch[i])), float(self.alpha[i]),
                     bool(self.both_collided[i]))


def _ro(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def label_pairs(features0: SegmentFeatures, features1: SegmentFeatures, scale: RiskScale,
                rules: PreferenceRules = PreferenceRules()) -> Labels:
    """Labels for M pairs (segment 0 features, segment 1 features), vectorised.

    ``scale`` is normally ``risk_scale(concat(features0.risk, features1.risk), rules)``.
    """
    m = len(features0)
    if len(features1) != m:
        raise ValueError(f"features0 has {m} segments, features1 {len(features1)}")
    c0 = features0.collided.astype(bool)
    c1 = features1.collided.astype(bool)
    one = c0 ^ c1
    both = c0 & c1

    if rules.progress_window == "before_first":
        q0, q1 = features0.progress.astype(np.float64), features1.progress.astype(np.float64)
    else:
        q0, q1 = features0.progress_after_first.astype(np.float64), features1.progress_after_first.astype(np.float64)
    by_dist = both if rules.both_collided == "final_distance" else np.zeros(m, dtype=bool)
    # Smaller final distance is better: compare negated distances.
    q0 = np.where(by_dist, -features0.final_goal_dist.astype(np.float64), q0)
    q1 = np.where(by_dist, -features1.final_goal_dist.astype(np.float64), q1)
    diff = q0 - q1
    win0 = diff > rules.tie_tol
    win1 = diff < -rules.tie_tol
    tie = ~(win0 | win1)

    pl, cl = rules.progress_label, rules.collision_label
    base0 = np.where(win0, pl, np.where(win1, 1.0 - pl, 0.5))
    base0 = np.where(one, np.where(c1, cl, 1.0 - cl), base0)

    alpha = scale.alpha(features0.risk, features1.risk, rules.risk_weight).reshape(m)
    if not rules.risk_on_collision:
        alpha = np.where(one, 0.0, alpha)
    y0 = base0 - alpha
    y1 = (1.0 - base0) + alpha
    y = np.stack([y0, y1], axis=1) if m else np.zeros((0, 2))

    branch = np.where(tie, Branch.NEUTRAL, np.where(by_dist, Branch.FINAL_DISTANCE, Branch.PROGRESS))
    branch = np.where(one, Branch.COLLISION, branch).astype(np.int8)
    return Labels(_ro(y.astype(np.float64)), _ro(branch), _ro(alpha.astype(np.float64)), _ro(both.copy()))


def label_pair(seg0: SegmentSummary, seg1: SegmentSummary, scale: RiskScale,
               rules: PreferenceRules = PreferenceRules()) -> Label:
    """The label of one pair (the same code path as :func:`label_pairs`)."""
    return label_pairs(SegmentFeatures.from_summaries([seg0]), SegmentFeatures.from_summaries([seg1]),
                       scale, rules)[0]


@dataclass(frozen=True, slots=True)
class LabelStatistics:
    """Summary of a label set.

    ``branch_counts`` maps branch names ("collision", "progress",
    "final_distance", "neutral") to counts; ``prefer0`` / ``prefer1`` /
    ``exact_half`` count labels with y0 > 0.5, < 0.5 and == 0.5 (the
    reference's loss gives weight 0 to exact 0.5). ``alpha_*`` describe the
    applied a; ``alpha_hist`` holds (counts, bin edges) over ``alpha_range``.
    """

    total: int
    branch_counts: dict[str, int]
    both_collided: int
    prefer0: int
    prefer1: int
    exact_half: int
    mean_y0: float
    alpha_mean: float
    alpha_std: float
    alpha_min: float
    alpha_max: float
    alpha_hist: tuple[tuple[int, ...], tuple[float, ...]] = field(default=((), ()))


def label_statistics(labels: Labels, *, bins: int = 10,
                     alpha_range: tuple[float, float] = (-0.1, 0.1)) -> LabelStatistics:
    """Counts per branch and the distribution of a (NaN moments when empty)."""
    if bins < 1:
        raise ValueError("bins must be >= 1")
    n = len(labels)
    counts = {b.name.lower(): int(np.count_nonzero(labels.branch == b)) for b in Branch}
    a = labels.alpha
    hist, edges = np.histogram(a, bins=bins, range=alpha_range)
    y0 = labels.y[:, 0] if n else np.zeros(0)
    nan = float("nan")
    return LabelStatistics(
        total=n,
        branch_counts=counts,
        both_collided=int(np.count_nonzero(labels.both_collided)),
        prefer0=int(np.count_nonzero(y0 > 0.5)),
        prefer1=int(np.count_nonzero(y0 < 0.5)),
        exact_half=int(np.count_nonzero(y0 == 0.5)),
        mean_y0=float(y0.mean()) if n else nan,
        alpha_mean=float(a.mean()) if n else nan,
        alpha_std=float(a.std()) if n else nan,
        alpha_min=float(a.min()) if n else nan,
        alpha_max=float(a.max()) if n else nan,
        alpha_hist=(tuple(int(c) for c in hist), tuple(float(e) for e in edges)),
    )
