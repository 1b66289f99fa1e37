"""From an offline dataset to labelled queries: the social preference feedback mechanism
(SPLC) or the simulated human-style annotator (HPR), on the same pairs.

The dataset is the dict of per-transition arrays of ``adapters.dataset_store``
(episode, step, outcome, danger, dmin, goal_dist, robot_pos, robot_goal, ...), with
its time step ``dt`` (from its meta.json: the HR reward's discomfort term is per second).
Pairs depend only on (sampling, seed, length), so SPLC and HPR label the very
same segments and can be compared pair by pair.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from splc_domain.dataset import OUTCOME_COLLISION, OUTCOME_SUCCESS, OUTCOME_TIMEOUT
from splc_domain.preferences.criteria import Branch, PreferenceRules, label_pairs, label_statistics, risk_scale
from splc_domain.preferences.handcrafted import HRParams, handcrafted_rewards
from splc_domain.preferences.segments import (EpisodeTable, SegmentPairs, StepArrays, gather, goal_distance_from_positions,
                                              pair_features, sample_reference_pairs, sample_uniform_pairs)
from splc_domain.preferences.teacher import TeacherParams, simulated_labels


@dataclass(frozen=True)
class LabelRequest:
    """What to label. ``rules`` "paper" (default) or "reference" selects the SPLC rule set."""

    method: str = "splc"
    queries: int = 2000
    sampling: str = "reference"
    length: int = 15
    rules: str = "paper"
    seed: int = 0
    teacher: TeacherParams = field(default_factory=lambda: TeacherParams(beta=1.0, gamma=0.9, eps_mistake=0.1))

    def __post_init__(self) -> None:
        if self.method not in ("splc", "hpr"):
            raise ValueError(f"method must be splc or hpr, got {self.method!r}")
        if self.sampling not in ("reference", "uniform"):
            raise ValueError(f"sampling must be reference or uniform, got {self.sampling!r}")
        if self.rules not in ("paper", "reference"):
            raise ValueError(f"rules must be paper or reference, got {self.rules!r}")
        if self.queries < 1 or self.length < 2:
            raise ValueError("queries must be >= 1 and length >= 2")

    def preference_rules(self) -> PreferenceRules:
        return PreferenceRules.paper() if self.rules == "paper" else PreferenceRules.reference()


@dataclass(frozen=True)
class LabelledQueries:
    pairs: SegmentPairs
    y: np.ndarray  # (M, 2): y0 = P(segment 0 preferred)
    branch: tuple[str, ...]
    alpha: np.ndarray
    features: dict[str, np.ndarray]  # per pair: collided0, progress0, risk0, ... (M,)
    stats: dict[str, float]


def step_arrays(arrays: Mapping[str, np.ndarray]) -> StepArrays:
    collision = np.asarray(arrays["outcome"]) == OUTCOME_COLLISION
    before = goal_distance_from_positions(arrays["robot_pos"], arrays["robot_goal"])
    return StepArrays.build(arrays["episode"], collision, arrays["danger"], arrays["goal_dist"], before)


def draw_pairs(arrays: Mapping[str, np.ndarray], request: LabelRequest) -> SegmentPairs:
    """Up to ``request.queries`` segment pairs of the dataset: fewer where it holds fewer (see ``too_few_pairs``)."""
    collision = np.asarray(arrays["outcome"]) == OUTCOME_COLLISION
    table = EpisodeTable.from_arrays(arrays["episode"], collision, arrays["step"])
    rng = np.random.default_rng(request.seed)
    if request.sampling == "reference":
        return sample_reference_pairs(table, rng, num_pairs=request.queries, length=request.length)
    return sample_uniform_pairs(table, rng, request.queries, length=request.length)


def too_few_pairs(found: int, request: LabelRequest) -> str:
    """Why ``found`` pairs cannot serve ``request`` (the request must change: the labeller's ``queries``)."""
    return (f"the dataset gives only {found} pairs with {request.sampling} sampling; "
            f"asked for {request.queries} (the reference scheme needs 5 episodes per query)")


def sample_pairs(arrays: Mapping[str, np.ndarray], request: LabelRequest) -> SegmentPairs:
    """Exactly ``request.queries`` segment pairs of the dataset; ValueError where it holds fewer."""
    pairs = draw_pairs(arrays, request)
    if len(pairs) < request.queries:
        raise ValueError(too_few_pairs(len(pairs), request))
    return pairs


def hr_rewards(arrays: Mapping[str, np.ndarray], dt: float, steps: StepArrays | None = None) -> np.ndarray:
    """The handcrafted reward of Mun et al. for every transition (the HR baseline column), ``dt`` s per step."""
    steps = steps or step_arrays(arrays)
    outcome = np.asarray(arrays["outcome"])
    return handcrafted_rewards(steps.goal_dist_before, steps.goal_dist_after, arrays["dmin"], outcome == OUTCOME_COLLISION,
                               outcome == OUTCOME_SUCCESS, outcome == OUTCOME_TIMEOUT, params=HRParams(dt=dt),
                               episode=arrays["episode"])


def label(arrays: Mapping[str, np.ndarray], request: LabelRequest, dt: float, pairs: SegmentPairs | None = None) -> LabelledQueries:
    """The labels of ``pairs`` (default: ``sample_pairs``'s) by ``request.method``: the social preference criteria
    (splc) or the simulated annotator on the handcrafted reward (hpr)."""
    steps = step_arrays(arrays)
    pairs = sample_pairs(arrays, request) if pairs is None else pairs
    f0, f1 = pair_features(steps, pairs)
    features = {"collided0": f0.collided.astype(np.float64), "collided1": f1.collided.astype(np.float64),
                "progress0": f0.progress, "progress1": f1.progress, "risk0": f0.risk, "risk1": f1.risk}
    if request.method == "splc":
        rules = request.preference_rules()
        labels = label_pairs(f0, f1, risk_scale(np.concatenate([f0.risk, f1.risk]), rules), rules)
        st = label_statistics(labels)
        stats = {"queries": float(st.total), **{f"branch/{k}": float(v) for k, v in st.branch_counts.items()},
                 "both_collided": float(st.both_collided), "prefer0": float(st.prefer0), "prefer1": float(st.prefer1),
                 "exact_half": float(st.exact_half), "alpha_mean": st.alpha_mean, "alpha_std": st.alpha_std,
                 "alpha_min": st.alpha_min, "alpha_max": st.alpha_max}
        names = tuple(Branch(int(b)).name.lower() for b in labels.branch)
        return LabelledQueries(pairs, labels.y, names, labels.alpha, features, stats)
    hr = hr_rewards(arrays, dt, steps)
    r0, r1 = gather(hr, pairs.starts(0), pairs.length), gather(hr, pairs.starts(1), pairs.length)
    t = simulated_labels(r0, r1, np.random.default_rng(request.seed + 1), request.teacher)
    names = tuple("equal" if e else "teacher" for e in t.equal)
    stats = {"queries": float(len(t)), "equal": float(t.equal.sum()), "flipped": float(t.flipped.sum()),
             "prefer0": float((t.preferred == 0).sum()), "prefer1": float((t.preferred == 1).sum()), "threshold": float(t.threshold)}
    return LabelledQueries(pairs, t.y, names, np.zeros(len(t)), features, stats)


def agreement(y_a: np.ndarray, y_b: np.ndarray) -> float:
    """Share of pairs, decided by both label sets, on which they prefer the same segment."""
    da, db = np.sign(y_a[:, 0] - y_a[:, 1]), np.sign(y_b[:, 0] - y_b[:, 1])
    both = (da != 0) & (db != 0)
    return float((da[both] == db[both]).mean()) if both.any() else float("nan")
