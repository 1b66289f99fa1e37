"""Every branch of the social preference labels, for the paper's and the reference's rules."""
from __future__ import annotations

import math

import numpy as np
import pytest

from splc_domain.preferences.criteria import (Branch, PreferenceRules, RiskScale, label_pair, label_pairs,
                                              label_statistics, risk_scale)
from splc_domain.preferences.segments import (EpisodeTable, SegmentFeatures, SegmentSummary, StepArrays,
                                              pair_features, sample_reference_pairs)

pytestmark = pytest.mark.unit

PAPER = PreferenceRules.paper()
REF = PreferenceRules.reference()
SCALE = RiskScale(0.0, 0.6)  # mu in units of D / 15


def seg(collided: bool = False, progress: float = 1.0, final: float = 5.0, danger: int = 0,
        progress_after_first: float | None = None) -> SegmentSummary:
    return SegmentSummary(collided, progress, final, danger, 15, progress_after_first)


def a_of(d0: int, d1: int, scale: RiskScale = SCALE) -> float:
    return 0.1 * math.tanh((d0 / 15 - d1 / 15) / scale.span)


def check(label, y0: float, branch: Branch, alpha: float) -> None:  # type: ignore[no-untyped-def]
    assert label.y0 == pytest.approx(y0, abs=1e-12)
    assert label.y1 == pytest.approx(1.0 - y0, abs=1e-12)
    assert label.branch is branch
    assert label.alpha == pytest.approx(alpha, abs=1e-12)


# --- collision occurrence -------------------------------------------------

@pytest.mark.parametrize("rules", [PAPER, REF], ids=["paper", "reference"])
def test_only_segment0_collided(rules: PreferenceRules) -> None:
    lab = label_pair(seg(True, progress=3.0, danger=4), seg(False, progress=0.0, danger=1), SCALE, rules)
    a = a_of(4, 1) if rules.risk_on_collision else 0.0
    check(lab, 0.1 - a, Branch.COLLISION, a)
    assert not lab.both_collided


@pytest.mark.parametrize("rules", [PAPER, REF], ids=["paper", "reference"])
def test_only_segment1_collided(rules: PreferenceRules) -> None:
    lab = label_pair(seg(False, progress=0.0, danger=2), seg(True, progress=3.0, danger=5), SCALE, rules)
    a = a_of(2, 5) if rules.risk_on_collision else 0.0
    check(lab, 0.9 - a, Branch.COLLISION, a)


def test_paper_collision_labels_ignore_risk() -> None:
    lab = label_pair(seg(False, danger=9), seg(True, danger=0), SCALE, PAPER)
    assert lab.y == (0.9, pytest.approx(0.1))
    assert lab.alpha == 0.0


# --- both collided --------------------------------------------------------

def test_paper_both_collided_falls_through_to_progress() -> None:
    # segment 0 progresses more but ends farther from the goal: the paper looks at progress only
    lab = label_pair(seg(True, progress=2.0, final=3.0, danger=3), seg(True, progress=1.0, final=1.0, danger=1),
                     SCALE, PAPER)
    check(lab, 0.7 - a_of(3, 1), Branch.PROGRESS, a_of(3, 1))
    assert lab.both_collided
    lab = label_pair(seg(True, progress=1.0, final=1.0), seg(True, progress=2.0, final=3.0), SCALE, PAPER)
    check(lab, 0.3, Branch.PROGRESS, 0.0)
    lab = label_pair(seg(True, progress=1.0, final=1.0), seg(True, progress=1.0, final=3.0), SCALE, PAPER)
    check(lab, 0.5, Branch.NEUTRAL, 0.0)


def test_reference_both_collided_ranked_by_final_distance() -> None:
    s_near = seg(True, progress=1.0, final=1.0, danger=2)
    s_far = seg(True, progress=2.0, final=3.0, danger=6)
    lab = label_pair(s_near, s_far, SCALE, REF)
    check(lab, 0.7 - a_of(2, 6), Branch.FINAL_DISTANCE, a_of(2, 6))
    assert lab.both_collided
    lab = label_pair(s_far, s_near, SCALE, REF)
    check(lab, 0.3 - a_of(6, 2), Branch.FINAL_DISTANCE, a_of(6, 2))
    lab = label_pair(seg(True, progress=2.0, final=1.5, danger=1), seg(True, progress=0.0, final=1.5), SCALE, REF)
    check(lab, 0.5 - a_of(1, 0), Branch.NEUTRAL, a_of(1, 0))


# --- goal progress ---------------------------------------------------------

@pytest.mark.parametrize("rules", [PAPER, REF], ids=["paper", "reference"])
def test_neither_collided_progress_branches(rules: PreferenceRules) -> None:
    lab = label_pair(seg(progress=2.0, danger=3), seg(progress=1.0, danger=0), SCALE, rules)
    check(lab, 0.7 - a_of(3, 0), Branch.PROGRESS, a_of(3, 0))
    lab = label_pair(seg(progress=1.0, danger=3), seg(progress=2.0, danger=0), SCALE, rules)
    check(lab, 0.3 - a_of(3, 0), Branch.PROGRESS, a_of(3, 0))
    lab = label_pair(seg(progress=1.25, danger=3), seg(progress=1.25, danger=0), SCALE, rules)
    check(lab, 0.5 - a_of(3, 0), Branch.NEUTRAL, a_of(3, 0))
    assert not lab.both_collided


def test_neutral_label_is_half_minus_a_half_plus_a() -> None:
    lab = label_pair(seg(progress=0.0, danger=0), seg(progress=0.0, danger=6), SCALE, PAPER)
    a = a_of(0, 6)
    assert a < 0
    assert lab.y0 == pytest.approx(0.5 - a) and lab.y1 == pytest.approx(0.5 + a)
    plain = label_pair(seg(progress=0.0), seg(progress=0.0), SCALE, PAPER)
    assert plain.y == (0.5, 0.5) and plain.branch is Branch.NEUTRAL


def test_exact_tie_default_and_tolerance() -> None:
    s0, s1 = seg(progress=1.0 + 1e-12), seg(progress=1.0)
    assert label_pair(s0, s1, SCALE, PAPER).branch is Branch.PROGRESS
    loose = PreferenceRules(tie_tol=1e-9)
    assert label_pair(s0, s1, SCALE, loose).branch is Branch.NEUTRAL
    assert label_pair(seg(progress=1.1), s1, SCALE, loose).branch is Branch.PROGRESS


def test_progress_window_option() -> None:
    # the paper's eta and the reference's (after the first step) disagree here
    s0 = seg(progress=2.0, progress_after_first=0.5)
    s1 = seg(progress=1.0, progress_after_first=1.0)
    assert label_pair(s0, s1, SCALE, PAPER).y0 == pytest.approx(0.7)
    assert label_pair(s0, s1, SCALE, REF).y0 == pytest.approx(0.3)


# --- risk exposure ------------------------------------------------------------

@pytest.mark.parametrize("rules", [PAPER, REF], ids=["paper", "reference"])
def test_more_danger_in_segment0_lowers_its_preference(rules: PreferenceRules) -> None:
    for p0, p1 in ((2.0, 1.0), (1.0, 2.0), (1.0, 1.0)):
        calm = label_pair(seg(progress=p0, danger=0), seg(progress=p1, danger=0), SCALE, rules)
        risky = label_pair(seg(progress=p0, danger=5), seg(progress=p1, danger=0), SCALE, rules)
        safer = label_pair(seg(progress=p0, danger=0), seg(progress=p1, danger=5), SCALE, rules)
        assert risky.alpha > 0 > safer.alpha
        assert risky.y0 < calm.y0 < safer.y0
        assert risky.branch is calm.branch is safer.branch


def test_alpha_formula() -> None:
    scale = RiskScale(1 / 15, 7 / 15)
    lab = label_pair(seg(progress=2.0, danger=5), seg(progress=1.0, danger=2), scale, PAPER)
    assert lab.alpha == pytest.approx(0.1 * math.tanh(3 / 6))


@pytest.mark.parametrize("rules", [PAPER, REF], ids=["paper", "reference"])
def test_equal_mu_range_guard(rules: PreferenceRules) -> None:
    scale = risk_scale(np.full(10, 2 / 15), rules)
    assert scale.span == 0.0
    lab = label_pair(seg(True, danger=2), seg(False, danger=2), scale, rules)
    assert lab.alpha == 0.0
    lab = label_pair(seg(progress=1.0, danger=4), seg(progress=0.0, danger=0), scale, rules)
    assert lab.alpha == 0.0 and lab.y0 == pytest.approx(0.7)


def test_risk_scale_minmax_and_reference_percentiles() -> None:
    values = np.array([0, 1, 1, 2, 2, 2, 3, 3, 4, 4, 4, 5, 5, 5, 6, 6, 7, 8, 9, 15]) / 15  # n = 20
    paper = risk_scale(values, PAPER)
    assert (paper.mu_min, paper.mu_max) == (0.0, 1.0)
    ref = risk_scale(values[::-1], REF)  # order does not matter
    # sorted v[int(0.05 * 20)] = v[1], v[int(0.95 * 20)] = v[19]
    assert ref.mu_min == pytest.approx(1 / 15) and ref.mu_max == pytest.approx(15 / 15)
    n = 7  # int(0.05 * 7) = 0, int(0.95 * 7) = 6
    v = np.arange(n) / 15
    r = risk_scale(v, REF)
    assert r.mu_min == 0.0 and r.mu_max == pytest.approx(6 / 15)
    v = np.arange(100) / 1500
    r = risk_scale(v, REF)
    assert r.mu_min == pytest.approx(5 / 1500) and r.mu_max == pytest.approx(95 / 1500)
    with pytest.raises(ValueError):
        risk_scale([], PAPER)


# --- invariants ---------------------------------------------------------------

def random_features(rng: np.random.Generator, m: int) -> SegmentFeatures:
    progress = np.round(rng.normal(0.0, 1.0, m), 1)  # rounding makes ties happen
    return SegmentFeatures(
        collided=rng.random(m) < 0.3,
        progress=progress,
        progress_after_first=progress - np.round(rng.random(m), 1),
        final_goal_dist=np.round(rng.uniform(0, 8, m), 1),
        danger_count=rng.integers(0, 16, m),
        length=np.full(m, 15),
    )


@pytest.mark.parametrize("rules", [PAPER, REF, PreferenceRules(tie_tol=0.05)], ids=["paper", "reference", "tol"])
def test_labels_sum_to_one_and_lie_in_unit_interval(rules: PreferenceRules) -> None:
    rng = np.random.default_rng(3)
    f0, f1 = random_features(rng, 4000), random_features(rng, 4000)
    scale = risk_scale(np.concatenate([f0.risk, f1.risk]), rules)
    labels = label_pairs(f0, f1, scale, rules)
    assert labels.y.shape == (4000, 2)
    assert np.allclose(labels.y.sum(axis=1), 1.0, atol=1e-12)
    assert np.all(labels.y >= 0.0) and np.all(labels.y <= 1.0)
    assert np.all(np.abs(labels.alpha) < rules.risk_weight)
    # every branch the rule set can produce does occur
    seen = set(np.unique(labels.branch).tolist())
    expected = {Branch.COLLISION, Branch.PROGRESS, Branch.NEUTRAL}
    if rules.both_collided == "final_distance":
        expected.add(Branch.FINAL_DISTANCE)
    assert seen == {int(b) for b in expected}
    # the vectorised labels match the one-pair function
    for i in range(0, 4000, 97):
        one = label_pair(f0[i], f1[i], scale, rules)
        assert one.y0 == pytest.approx(labels.y[i, 0]) and one.branch == labels.branch[i]


def test_label_arrays_are_read_only() -> None:
    f = SegmentFeatures.from_summaries([seg()])
    labels = label_pairs(f, f, SCALE)
    with pytest.raises(ValueError):
        labels.y[0, 0] = 1.0


def test_rules_validation() -> None:
    with pytest.raises(ValueError):
        PreferenceRules(both_collided="nope")
    with pytest.raises(ValueError):
        PreferenceRules(risk_scale="median")
    with pytest.raises(ValueError):
        PreferenceRules(collision_label=0.95, risk_on_collision=True)  # 0.95 + 0.1 > 1
    with pytest.raises(ValueError):
        PreferenceRules(tie_tol=-1.0)
    assert PreferenceRules(collision_label=0.95).collision_label == 0.95  # fine without risk on collisions
    assert PreferenceRules.paper() == PreferenceRules()


def test_label_statistics() -> None:
    f0 = SegmentFeatures.from_summaries([seg(True), seg(False, 2.0, danger=3), seg(False, 1.0), seg(True, final=1.0)])
    f1 = SegmentFeatures.from_summaries([seg(False), seg(False, 1.0), seg(False, 1.0), seg(True, final=2.0)])
    labels = label_pairs(f0, f1, SCALE, REF)
    st = label_statistics(labels, bins=4)
    assert st.total == 4
    assert st.branch_counts == {"collision": 1, "progress": 1, "final_distance": 1, "neutral": 1}
    assert st.both_collided == 1
    assert (st.prefer0, st.prefer1, st.exact_half) == (2, 1, 1)
    assert sum(st.alpha_hist[0]) == 4 and len(st.alpha_hist[1]) == 5
    assert st.alpha_max == pytest.approx(a_of(3, 0)) and st.alpha_min == 0.0
    none = SegmentFeatures.from_summaries([])
    empty = label_statistics(label_pairs(none, none, SCALE))
    assert empty.total == 0 and math.isnan(empty.alpha_mean)


def test_end_to_end_reference_pipeline() -> None:
    """Dataset -> reference pairs -> features -> scale -> labels."""
    rng = np.random.default_rng(11)
    lengths = rng.integers(10, 60, 60)
    episode = np.repeat(np.arange(60), lengths)
    n = episode.shape[0]
    collision = np.zeros(n, dtype=bool)
    ends = np.cumsum(lengths) - 1
    collision[ends[rng.random(60) < 0.3]] = True
    after = rng.uniform(0, 8, n)
    steps = StepArrays.build(episode, collision, rng.random(n) < 0.2, after, rng.uniform(0, 8, n))
    table = EpisodeTable.from_arrays(episode, collision)
    pairs = sample_reference_pairs(table, np.random.default_rng(42))
    f0, f1 = pair_features(steps, pairs)
    assert np.array_equal(f0.collided, table.collided[[table.position(e) for e in pairs.episode0]])
    scale = risk_scale(np.concatenate([f0.risk, f1.risk]), REF)
    labels = label_pairs(f0, f1, scale, REF)
    assert len(labels) == len(pairs) > 0
    assert np.allclose(labels.y.sum(axis=1), 1.0)
    col = labels.branch == Branch.COLLISION
    assert np.all(labels.y[col & f0.collided, 0] < 0.2) and np.all(labels.y[col & f1.collided, 0] > 0.8)
