"""Legs -> person observations, and the scan-frame -> odom-frame transform.

Pairing rule (documented in :class:`~splc_domain.tracking.config.TrackerConfig`):

* two leg candidates at most ``pair_max_distance`` apart are one person,
  observed at their midpoint (which is the body centre in the gait model: the
  legs swing in anti-phase about it). Pairs minimise the total leg distance,
  a leg left alone costing ``pair_max_distance`` (:func:`pair_legs`), so two
  people side by side are not paired across their inner legs;
* a two-leg blob (legs side by side, merged in one cluster) is one person at
  the blob's centre;
* a leg left over is a *single-leg* observation: its partner is probably
  occluded (by the other leg or another person). It is the weakest evidence,
  so it carries a larger measurement noise and, by default, only updates an
  existing track (see :mod:`splc_domain.tracking.tracker`).
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np


class ObsKind(enum.Enum):
    PAIR = 0
    BLOB = 1
    SINGLE = 2


@dataclass(frozen=True, slots=True)
class PersonObservation:
    """One person seen in one scan: ``position`` (2,) in the frame it was made in."""

    position: np.ndarray
    kind: ObsKind


#: Connected groups of legs up to this size are paired exactly (DP over
#: subsets, 2^8 states); larger ones, rare, fall back to greedy pairing.
EXACT_GROUP_LIMIT = 8


def claim_legs(legs: np.ndarray, track_xy: np.ndarray, radius: float) -> np.ndarray:
    """Index of the nearest predicted track within ``radius`` of each leg, -1 for none, (n,)."""
    if len(legs) == 0 or len(track_xy) == 0:
        return np.full(len(legs), -1)
    diff = legs[:, None, :] - track_xy[None, :, :]
    dist = np.sqrt((diff * diff).sum(axis=2))
    nearest = dist.argmin(axis=1)
    return np.where(dist[np.arange(len(legs)), nearest] <= radius, nearest, -1)


def pair_legs(
    legs: np.ndarray, max_distance: float, owners: np.ndarray | None = None
) -> tuple[list[tuple[int, int]], list[int]]:
    """Pair leg centres ``legs`` (n,2): (pairs, unpaired indices).

    ``owners`` (n,), from :func:`claim_legs`, forbids pairing two legs
    claimed by different tracks: two people passing close by, each with one
    leg hidden, would otherwise make one phantom person between them.

    Minimum-cost matching where a pair costs the legs' distance (at most
    ``max_distance``) and a leg left alone costs ``max_distance``. Unlike a
    greedy closest-first rule, this does not pair the inner legs of two
    people walking side by side just because they are the closest two: it
    prefers the two own-leg pairs, whose total is lower.
    """
    n = len(legs)
    if n < 2:
        return [], list(range(n))
    diff = legs[:, None, :] - legs[None, :, :]
    dist_a = np.sqrt((diff * diff).sum(axis=2))
    near_a = dist_a <= max_distance
    np.fill_diagonal(near_a, False)
    if owners is not None:
        o = np.asarray(owners)
        near_a &= ~((o[:, None] >= 0) & (o[None, :] >= 0) & (o[:, None] != o[None, :]))
    # A handful of legs: plain Python lists beat per-element numpy indexing.
    dist: list[list[float]] = dist_a.tolist()
    adj: list[list[int]] = [[] for _ in range(n)]
    rows, cols = np.nonzero(near_a)
    for i, j in zip(rows.tolist(), cols.tolist()):
        adj[i].append(j)
    pairs: list[tuple[int, int]] = []
    single: list[int] = []
    for group in _components(adj):
        if len(group) == 1:
            single.append(group[0])
        elif len(group) == 2:
            pairs.append((group[0], group[1]))  # the common case: one person, both legs
        elif len(group) <= EXACT_GROUP_LIMIT:
            p, s = _exact(group, dist, adj, max_distance)
            pairs += p
            single += s
        else:
            p, s = _greedy(group, dist, adj)
            pairs += p
            single += s
    return pairs, sorted(single)


def _components(adj: list[list[int]]) -> list[list[int]]:
    """Connected components of the 'could be one person' graph, each sorted."""
    seen = [False] * len(adj)
    out: list[list[int]] = []
    for start in range(len(adj)):
        if seen[start]:
            continue
        seen[start] = True
        stack, group = [start], []
        while stack:
            k = stack.pop()
            group.append(k)
            for j in adj[k]:
                if not seen[j]:
                    seen[j] = True
                    stack.append(j)
        out.append(sorted(group))
    return out


def _exact(group: list[int], dist: list[list[float]], adj: list[list[int]], single_cost: float
           ) -> tuple[list[tuple[int, int]], list[int]]:
    """Minimum-cost pairing of one small group by DP over the subsets still unassigned."""
    m = len(group)
    pos = {g: k for k, g in enumerate(group)}
    nbrs = [[pos[j] for j in adj[g] if pos[j] > k] for k, g in enumerate(group)]  # higher members only
    best: dict[int, tuple[float, int]] = {0: (0.0, -1)}  # mask -> (cost, partner of the lowest member or -1)

    def solve(mask: int) -> float:
        hit = best.get(mask)
        if hit is not None:
            return hit[0]
        i = (mask & -mask).bit_length() - 1  # lowest remaining member
        rest = mask & ~(1 << i)
        cost, choice = single_cost + solve(rest), -1
        for j in nbrs[i]:
            if rest >> j & 1:
                c = dist[group[i]][group[j]] + solve(rest & ~(1 << j))
                if c < cost:
                    cost, choice = c, j
        best[mask] = (cost, choice)
        return cost

    mask = (1 << m) - 1
    solve(mask)
    pairs: list[tuple[int, int]] = []
    single: list[int] = []
    while mask:
        i = (mask & -mask).bit_length() - 1
        j = best[mask][1]
        mask &= ~(1 << i)
        if j < 0:
            single.append(group[i])
        else:
            mask &= ~(1 << j)
            pairs.append((group[i], group[j]))
    return pairs, single


def _greedy(group: list[int], dist: list[list[float]], adj: list[list[int]]) -> tuple[list[tuple[int, int]], list[int]]:
    """Closest-first pairing of one (large) group."""
    cand = sorted((dist[a][b], a, b) for a in group for b in adj[a] if b > a)
    used: set[int] = set()
    pairs: list[tuple[int, int]] = []
    for _, a, b in cand:
        if a not in used and b not in used:
            used.update((a, b))
            pairs.append((a, b))
    return pairs, [k for k in group if k not in used]


def people_from_legs(
    legs: np.ndarray,
    blobs: np.ndarray,
    max_distance: float,
    fragments: np.ndarray | None = None,
    fragment_distance: float = 0.0,
    owners: np.ndarray | None = None,
    fragment_owners: np.ndarray | None = None,
) -> list[PersonObservation]:
    """Person observations from leg centres (n,2), two-leg blob centres (m,2) and fragments (f,2).

    A leg left unpaired is paired with its nearest free fragment within
    ``fragment_distance``; a leg still alone is a SINGLE observation.
    ``owners`` (legs) and ``fragment_owners`` (fragments) are track claims
    as in :func:`pair_legs`: a leg never takes a fragment another track claims.
    """
    pairs, single = pair_legs(legs, max_distance, owners)
    out = [PersonObservation((legs[a] + legs[b]) / 2.0, ObsKind.PAIR) for a, b in pairs]
    out += [PersonObservation(np.asarray(b, dtype=float), ObsKind.BLOB) for b in blobs]
    if fragments is not None and len(fragments) and single and fragment_distance > 0.0:
        free = np.ones(len(fragments), dtype=bool)
        alone: list[int] = []
        for k in single:
            d = np.hypot(*(fragments - legs[k]).T)
            d[~free] = np.inf
            if owners is not None and fragment_owners is not None and owners[k] >= 0:
                d[(fragment_owners >= 0) & (fragment_owners != owners[k])] = np.inf
            j = int(np.argmin(d))
            if d[j] <= fragment_distance:
                free[j] = False
                out.append(PersonObservation((legs[k] + fragments[j]) / 2.0, ObsKind.PAIR))
            else:
                alone.append(k)
        single = alone
    out += [PersonObservation(legs[k].copy(), ObsKind.SINGLE) for k in single]
    return out


def to_odom(xy: np.ndarray, pose: tuple[float, float, float] | np.ndarray) -> np.ndarray:
    """Points (n,2) of the robot frame into the odom frame, robot pose ``(x, y, yaw)`` in odom.

    Tracking in odom rather than the robot frame keeps the robot's own motion
    out of the pedestrians' velocities: a standing person stays put while the
    robot drives and turns past.
    """
    x, y, yaw = (float(v) for v in pose)
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(yaw)):
        raise ValueError(f"robot_pose must be finite, got {pose!r}")
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -s], [s, c]])
    return np.asarray(xy, dtype=float).reshape(-1, 2) @ rot.T + np.array([x, y])
