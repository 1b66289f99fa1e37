"""Legs -> person observations, and the scan-frame -> odom-frame transform.

Pairing rule (documented in :class:`~splc_domain.tracking.config.TrackerConfig`):

* two leg candidates at most ``pair_max_distance`` apart are one person,
  observed at their midpoint (which is the body centre in the gait model: the
  legs swing in anti-phase about it). Pairs are taken greedily, closest
  first, so a leg joins its nearest free neighbour;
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


def pair_legs(legs: np.ndarray, max_distance: float) -> tuple[list[tuple[int, int]], list[int]]:
    """Greedy closest-first pairing of leg centres ``legs`` (n,2): (pairs, unpaired indices)."""
    n = len(legs)
    if n < 2:
        return [], list(range(n))
    diff = legs[:, None, :] - legs[None, :, :]
    dist = np.sqrt((diff * diff).sum(axis=2))
    dist[np.tril_indices(n)] = np.inf  # each unordered pair once, never a leg with itself
    used = np.zeros(n, dtype=bool)
    pairs: list[tuple[int, int]] = []
    flat = dist.ravel()
    for k in np.argsort(flat, kind="stable").tolist():
        if flat[k] > max_distance:
            break
        a, b = divmod(k, n)
        if not used[a] and not used[b]:
            used[a] = used[b] = True
            pairs.append((a, b))
    return pairs, np.flatnonzero(~used).tolist()


def people_from_legs(
    legs: np.ndarray,
    blobs: np.ndarray,
    max_distance: float,
    fragments: np.ndarray | None = None,
    fragment_distance: float = 0.0,
) -> list[PersonObservation]:
    """Person observations from leg centres (n,2), two-leg blob centres (m,2) and fragments (f,2).

    A leg left unpaired is paired with its nearest free fragment within
    ``fragment_distance``; a leg still alone is a SINGLE observation.
    """
    pairs, single = pair_legs(legs, max_distance)
    out = [PersonObservation((legs[a] + legs[b]) / 2.0, ObsKind.PAIR) for a, b in pairs]
    out += [PersonObservation(np.asarray(b, dtype=float), ObsKind.BLOB) for b in blobs]
    if fragments is not None and len(fragments) and single and fragment_distance > 0.0:
        free = np.ones(len(fragments), dtype=bool)
        alone: list[int] = []
        for k in single:
            d = np.hypot(*(fragments - legs[k]).T)
            d[~free] = np.inf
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
