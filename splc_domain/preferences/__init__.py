"""Preference labels for SPLC and its baselines (pure numpy).

* :mod:`.segments`: segment views, pair sampling (reference and uniform), features.
* :mod:`.criteria`: the social preference feedback mechanism (paper and reference rules).
* :mod:`.handcrafted`: the HR reward of Mun et al.
* :mod:`.teacher`: the B-Pref-style simulated annotator (HPR) and human-label parsing.
"""

from .criteria import (Branch, Label, Labels, LabelStatistics, PreferenceRules, RiskScale, label_pair, label_pairs,
                       label_statistics, risk_scale)
from .handcrafted import HRBranch, HRParams, handcrafted_branches, handcrafted_rewards
from .segments import (DEFAULT_SEGMENT_LENGTH, EpisodeTable, Segment, SegmentFeatures, SegmentPairs, SegmentSummary,
                       StepArrays, gather, goal_distance_from_observations, goal_distance_from_positions,
                       pair_features, reference_danger, sample_reference_pairs, sample_uniform_pairs,
                       segment_features, window_indices)
from .teacher import (TeacherLabels, TeacherParams, equal_threshold, load_human_labels, myopic_weights,
                      segment_returns, simulated_labels)

__all__ = [
    "DEFAULT_SEGMENT_LENGTH", "Branch", "EpisodeTable", "HRBranch", "HRParams", "Label", "LabelStatistics", "Labels",
    "PreferenceRules", "RiskScale", "Segment", "SegmentFeatures", "SegmentPairs", "SegmentSummary", "StepArrays",
    "TeacherLabels", "TeacherParams", "equal_threshold", "gather", "goal_distance_from_observations",
    "goal_distance_from_positions", "handcrafted_branches", "handcrafted_rewards", "label_pair", "label_pairs",
    "label_statistics", "load_human_labels", "myopic_weights", "pair_features", "reference_danger", "risk_scale",
    "sample_reference_pairs", "sample_uniform_pairs", "segment_features", "segment_returns", "simulated_labels",
    "window_indices",
]
