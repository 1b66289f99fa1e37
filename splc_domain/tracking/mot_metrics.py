"""CLEAR MOT scoring of tracks against true pedestrians (Bernardin & Stiefelhagen 2008), one scan at a time.

Used by ``splc bench tracker`` and by the perception-in-the-loop evaluation, so both report the
same figures. The region of interest is ``EVAL_RADIUS_M`` around the robot; tracks and true
pedestrians are matched by the Hungarian method on distance, pairs beyond
``MATCH_THRESHOLD_M`` discarded, a previous correspondence kept while within the threshold;
outside the region nothing counts (a "don't care" border).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from splc_domain.tracking.tracker import Track

EVAL_RADIUS_M = 3.0
MATCH_THRESHOLD_M = 0.5


@dataclass
class MotTally:
    """Counts summed over scans: ground truth in the region, misses, false positives, ID switches."""

    gt: int = 0
    fn: int = 0
    fp: int = 0
    idsw: int = 0
    frames: int = 0
    pos_sq: list[float] = field(default_factory=list)
    vel_sq: list[float] = field(default_factory=list)
    sim_s: float = 0.0  # simulated time scored (the caller adds dt per scan), for ID switches per minute

    @property
    def mota(self) -> float:
        return 1.0 - (self.fn + self.fp + self.idsw) / self.gt if self.gt else float("nan")


def score_scan(tally: MotTally, tracks: list[Track], truth_xy: np.ndarray, truth_v: np.ndarray,
           robot_xy: np.ndarray, last_id: dict[int, int]) -> None:
    """Add one scan's CLEAR-MOT counts to ``tally``; ``last_id`` maps pedestrian -> last matched track id."""
    inside = np.hypot(*(truth_xy - robot_xy).T) <= EVAL_RADIUS_M
    track_xy = np.array([t.position for t in tracks]).reshape(-1, 2)
    track_in = np.hypot(*(track_xy - robot_xy).T) <= EVAL_RADIUS_M
    matched_gt: dict[int, int] = {}
    if len(tracks):
        dist = np.hypot(*(truth_xy[:, None, :] - track_xy[None, :, :]).transpose(2, 0, 1))
        # CLEAR MOT: a correspondence from the previous scan that is still
        # within the threshold is kept; only the rest is matched afresh.
        index_of = {t.id: k for k, t in enumerate(tracks)}
        for g, tid in last_id.items():
            k = index_of.get(tid)
            if k is not None and dist[g, k] <= MATCH_THRESHOLD_M and k not in matched_gt.values():
                matched_gt[g] = k
        rest_g = [g for g in range(len(truth_xy)) if g not in matched_gt]
        taken = set(matched_gt.values())
        rest_t = [k for k in range(len(tracks)) if k not in taken]
        if rest_g and rest_t:
            sub = dist[np.ix_(rest_g, rest_t)]
            rows, cols = linear_sum_assignment(np.where(sub <= MATCH_THRESHOLD_M, sub, 1e6))
            for r, c in zip(rows.tolist(), cols.tolist()):
                if sub[r, c] <= MATCH_THRESHOLD_M:
                    matched_gt[rest_g[r]] = rest_t[c]
    matched_tracks = set(matched_gt.values())
    tally.frames += 1
    tally.gt += int(inside.sum())
    tally.fp += int(sum(1 for k in range(len(tracks)) if track_in[k] and k not in matched_tracks))
    for g in np.flatnonzero(inside).tolist():
        k = matched_gt.get(g)
        if k is None:
            tally.fn += 1
            continue
        tid = tracks[k].id
        if g in last_id and last_id[g] != tid:
            tally.idsw += 1
        last_id[g] = tid
        tally.pos_sq.append(float(np.sum((tracks[k].position - truth_xy[g]) ** 2)))
        tally.vel_sq.append(float(np.sum((tracks[k].velocity - truth_v[g]) ** 2)))
