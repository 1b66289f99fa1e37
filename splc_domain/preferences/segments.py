"""Trajectory segments of an offline dataset: views, pair sampling, features.

The dataset is a flat table of N transitions (one row per step) whose episodes
are contiguous runs of the ``episode`` id array. A :class:`Segment` is a window
of ``length`` consecutive transitions of one episode, addressed by the global
row index of its first transition.

Sampling
--------
``sample_reference_pairs``
    The reference code's scheme (``crowd_nav/mechanism.py``): an episode e with
    e = 0 (mod 5) gives segment 0 and episode e + 1 gives segment 1; both must
    have at least ``length`` steps, otherwise that group of five gives no pair.
    A collided episode contributes its last ``length`` steps; any other episode
    a uniformly random window. One pair per five episodes, in episode order,
    until ``num_pairs`` is reached.
``sample_uniform_pairs``
    Two random episodes with at least ``length`` steps, a uniform window in
    each; optionally a collided episode gives its last window (the collision
    ending) with probability ``collision_end_prob``.

Both are deterministic given a ``numpy.random.Generator``.

Features (per segment; row indices t = s .. s+L-1 for a segment starting at s)
------------------------------------------------------------------------------
collided
    Any collision flag in the window.
progress (eta, paper eq. "goal progress")
    ``goal_dist_before[s] - goal_dist_after[s+L-1]``: the distance to the goal
    before the first step minus the distance after the last step, so it covers
    the effect of all L actions. (Read literally, the paper's p_L is the
    position in s_L, i.e. before the L-th action; we take the end of the
    window instead, which is also the point the "final goal distance" uses.)
progress_after_first
    ``goal_dist_after[s] - goal_dist_after[s+L-1]``: what the reference code
    computes (its distance list is recorded after every ``env.step``, and it
    takes ``dis[s] - dis[s+L-1]``), i.e. L-1 steps of motion.
final_goal_dist
    ``goal_dist_after[s+L-1]``: the distance after the last step (the reference
    ranks both-collided pairs by it).
danger_count (D, reference) and risk (mu = D / L, paper eq. "risk exposure")
    Number of danger steps in the window, and that number over L. The two give
    the same preference risk when every segment has the same L, because the
    risk formula divides a difference by a range.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

DEFAULT_SEGMENT_LENGTH = 15
REFERENCE_PERIOD = 5

__all__ = [
    "DEFAULT_SEGMENT_LENGTH",
    "REFERENCE_PERIOD",
    "EpisodeTable",
    "Segment",
    "SegmentFeatures",
    "SegmentPairs",
    "SegmentSummary",
    "StepArrays",
    "gather",
    "goal_distance_from_observations",
    "goal_distance_from_positions",
    "pair_features",
    "reference_danger",
    "sample_reference_pairs",
    "sample_uniform_pairs",
    "segment_features",
    "window_indices",
]


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


def _check_length(length: int) -> None:
    if isinstance(length, bool) or not isinstance(length, int | np.integer) or length < 1:
        raise ValueError(f"segment length must be an integer >= 1, got {length!r}")


def _as_1d(name: str, a: object, n: int | None = None) -> np.ndarray:
    arr = np.asarray(a)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional, got shape {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise ValueError(f"{name} has {arr.shape[0]} rows, expected {n}")
    return arr


# ---------------------------------------------------------------------------
# Segments and episodes
# ---------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Segment:
    """A window of ``length`` consecutive transitions of episode ``episode``.

    ``start`` is the global row index of the first transition in the dataset
    arrays; the window is rows ``start .. start + length - 1``.
    """

    episode: int
    start: int
    length: int = DEFAULT_SEGMENT_LENGTH

    def __post_init__(self) -> None:
        _check_length(self.length)
        if self.start < 0:
            raise ValueError(f"segment start must be >= 0, got {self.start}")

    @property
    def stop(self) -> int:
        """One past the last row."""
        return self.start + self.length

    @property
    def last(self) -> int:
        """Row index of the last transition."""
        return self.start + self.length - 1

    @property
    def indices(self) -> np.ndarray:
        return np.arange(self.start, self.stop, dtype=np.int64)

    def as_slice(self) -> slice:
        return slice(self.start, self.stop)


@dataclass(frozen=True, slots=True, eq=False)
class EpisodeTable:
    """Episodes of a flat transition table, in order of appearance.

    ``ids[i]`` is the episode id, ``starts[i]`` its first row, ``lengths[i]`` its
    number of transitions, ``collided[i]`` whether any of its transitions has
    the collision flag (a collision ends an episode, so that is its last step).
    """

    ids: np.ndarray
    starts: np.ndarray
    lengths: np.ndarray
    collided: np.ndarray

    @classmethod
    def from_arrays(cls, episode: object, collision: object, step: object | None = None) -> "EpisodeTable":
        """Build the table from the per-transition episode id and collision flag.

        Every episode must be one contiguous run of rows. When ``step`` (the
        per-transition step index) is given, it must increase by exactly 1
        inside every episode, which is what makes "goal distance after row t-1
        = goal distance before row t" valid.
        """
        ep = _as_1d("episode", episode).astype(np.int64, copy=False)
        n = ep.shape[0]
        col = _as_1d("collision", collision, n).astype(bool, copy=False)
        if n == 0:
            empty = np.zeros(0, dtype=np.int64)
            return cls(_readonly(empty), _readonly(empty), _readonly(empty), _readonly(np.zeros(0, dtype=bool)))
        change = np.flatnonzero(ep[1:] != ep[:-1]) + 1
        starts = np.concatenate(([0], change)).astype(np.int64)
        lengths = np.diff(np.concatenate((starts, [n]))).astype(np.int64)
        ids = ep[starts]
        if np.unique(ids).shape[0] != ids.shape[0]:
            raise ValueError("every episode must be one contiguous run of rows; an episode id appears in several runs")
        if step is not None:
            st = _as_1d("step", step, n).astype(np.int64, copy=False)
            same = ep[1:] == ep[:-1]
            if np.any(st[1:][same] != st[:-1][same] + 1):
                raise ValueError("step index must increase by 1 inside every episode")
        collided = np.logical_or.reduceat(col, starts)
        return cls(_readonly(ids), _readonly(starts), _readonly(lengths), _readonly(collided))

    def __len__(self) -> int:
        return int(self.ids.shape[0])

    @property
    def ends(self) -> np.ndarray:
        """One past the last row of each episode."""
        return self.starts + self.lengths

    def position(self, episode_id: int) -> int:
        """Index into this table of the episode with id ``episode_id``."""
        hits = np.flatnonzero(self.ids == episode_id)
        if hits.shape[0] == 0:
            raise KeyError(f"no episode with id {episode_id}")
        return int(hits[0])


@dataclass(frozen=True, slots=True, eq=False)
class SegmentPairs:
    """M pairs of equal-length segments as arrays (segment 0 and segment 1)."""

    episode0: np.ndarray
    start0: np.ndarray
    episode1: np.ndarray
    start1: np.ndarray
    length: int = DEFAULT_SEGMENT_LENGTH

    def __post_init__(self) -> None:
        _check_length(self.length)
        m = self.start0.shape[0]
        for name in ("episode0", "episode1", "start1"):
            if getattr(self, name).shape != (m,):
                raise ValueError(f"{name} must have shape ({m},)")

    @classmethod
    def from_pairs(cls, pairs: Iterable[tuple[Segment, Segment]], length: int | None = None) -> "SegmentPairs":
        pairs = list(pairs)
        lengths = {s.length for p in pairs for s in p}
        if length is None:
            if len(lengths) > 1:
                raise ValueError(f"segments of different lengths {sorted(lengths)}")
            length = lengths.pop() if lengths else DEFAULT_SEGMENT_LENGTH
        elif lengths - {length}:
            raise ValueError(f"all segments must have length {length}, got {sorted(lengths)}")

        def col(side: int, attr: str) -> np.ndarray:
            return _readonly(np.array([getattr(p[side], attr) for p in pairs], dtype=np.int64))

        return cls(col(0, "episode"), col(0, "start"), col(1, "episode"), col(1, "start"), int(length))

    def __len__(self) -> int:
        return int(self.start0.shape[0])

    def pair(self, i: int) -> tuple[Segment, Segment]:
        return (Segment(int(self.episode0[i]), int(self.start0[i]), self.length),
                Segment(int(self.episode1[i]), int(self.start1[i]), self.length))

    def __iter__(self):  # type: ignore[no-untyped-def]
        return (self.pair(i) for i in range(len(self)))

    def starts(self, side: int) -> np.ndarray:
        if side not in (0, 1):
            raise ValueError("side must be 0 or 1")
        return self.start0 if side == 0 else self.start1

    def index_matrix(self, side: int) -> np.ndarray:
        """(M, L) global row indices of segment ``side`` of every pair."""
        return window_indices(self.starts(side), self.length)


def window_indices(starts: object, length: int = DEFAULT_SEGMENT_LENGTH) -> np.ndarray:
    """(M, L) int64 row indices ``starts[:, None] + arange(L)``."""
    _check_length(length)
    s = _as_1d("starts", starts).astype(np.int64, copy=False)
    return s[:, None] + np.arange(length, dtype=np.int64)[None, :]


def gather(values: object, starts: object, length: int = DEFAULT_SEGMENT_LENGTH) -> np.ndarray:
    """Per-segment copies of a per-transition array: shape (M, L, *values.shape[1:])."""
    v = np.asarray(values)
    idx = window_indices(starts, length)
    if idx.size and (idx.min() < 0 or idx.max() >= v.shape[0]):
        raise IndexError("a segment reaches outside the transition arrays")
    return v[idx]


# ---------------------------------------------------------------------------
# Pair sampling
# ---------------------------------------------------------------------------


def _window_start(episodes: EpisodeTable, pos: int, length: int, rng: np.random.Generator,
                  last_if_collided: bool) -> int:
    """Start row of a window in episode ``pos``: its last window if it collided
    (and ``last_if_collided``), else a uniform start in [0, T - L]; only the
    uniform case draws from ``rng`` (one ``integers`` call)."""
    start, n = int(episodes.starts[pos]), int(episodes.lengths[pos])
    if last_if_collided and bool(episodes.collided[pos]):
        return start + n - length
    return start + int(rng.integers(0, n - length + 1))


def sample_reference_pairs(episodes: EpisodeTable, rng: np.random.Generator, *,
                           num_pairs: int | None = None, length: int = DEFAULT_SEGMENT_LENGTH,
                           period: int = REFERENCE_PERIOD, index_by: str = "id") -> SegmentPairs:
    """The reference code's pairs: episode e = 0 (mod ``period``) and episode e+1.

    ``index_by="id"`` reads e from the episode id (the reference numbers its
    episodes 0, 1, 2, ... in collection order, so ids should be that counter;
    an id offset that is a multiple of 5, e.g. seeds 2000 + k, changes
    nothing), and segment 1 comes from the episode whose id is e + 1.
    ``index_by="ordinal"`` uses the position in the table instead (e is the
    0-based rank of the episode, e + 1 the next episode in the table).

    A group gives a pair only when both episodes exist and have at least
    ``length`` steps; otherwise it is skipped (the reference then waits for the
    next group). Pairs come out in episode order, at most ``num_pairs`` of
    them (None: every group). Random draws: for each pair, one
    ``rng.integers`` for segment 0 unless its episode collided, then one for
    segment 1 unless its episode collided.
    """
    _check_length(length)
    if period < 2:
        raise ValueError("period must be >= 2")
    if index_by not in ("id", "ordinal"):
        raise ValueError(f"index_by must be 'id' or 'ordinal', got {index_by!r}")
    if num_pairs is not None and num_pairs < 0:
        raise ValueError("num_pairs must be >= 0")
    pos_of = {int(e): i for i, e in enumerate(episodes.ids)}
    keys = episodes.ids if index_by == "id" else np.arange(len(episodes))
    chosen: list[tuple[Segment, Segment]] = []
    for i, key in enumerate(keys):
        if num_pairs is not None and len(chosen) >= num_pairs:
            break
        if int(key) % period != 0:
            continue
        j = pos_of.get(int(key) + 1) if index_by == "id" else (i + 1 if i + 1 < len(episodes) else None)
        if j is None:
            continue
        if episodes.lengths[i] < length or episodes.lengths[j] < length:
            continue
        s0 = _window_start(episodes, i, length, rng, last_if_collided=True)
        s1 = _window_start(episodes, j, length, rng, last_if_collided=True)
        chosen.append((Segment(int(episodes.ids[i]), s0, length), Segment(int(episodes.ids[j]), s1, length)))
    return SegmentPairs.from_pairs(chosen, length)


def sample_uniform_pairs(episodes: EpisodeTable, rng: np.random.Generator, num_pairs: int, *,
                         length: int = DEFAULT_SEGMENT_LENGTH, collision_end_prob: float = 0.0,
                         distinct_episodes: bool = True) -> SegmentPairs:
    """Uniform random pairs: random eligible episodes (>= ``length`` steps), random windows.

    For each pair two episodes are drawn uniformly from the eligible ones
    (two different ones when ``distinct_episodes`` and at least two exist).
    Each segment is a uniform window of its episode, except that a collided
    episode gives its last window (ending in the collision) with probability
    ``collision_end_prob`` (0: no bias; 1: always, as in the reference).
    Random draws, all vectorised and in this order: the episode choice
    (M x 2), one uniform per segment for the collision-ending coin (M x 2),
    one ``integers`` per segment for the window start (M x 2, drawn even
    where the collision ending is used, so the streams do not shift).
    """
    _check_length(length)
    if num_pairs < 0:
        raise ValueError("num_pairs must be >= 0")
    if not 0.0 <= collision_end_prob <= 1.0:
        raise ValueError("collision_end_prob must lie in [0, 1]")
    eligible = np.flatnonzero(episodes.lengths >= length)
    if num_pairs and eligible.shape[0] == 0:
        raise ValueError(f"no episode has at least {length} steps")
    m = int(num_pairs)
    if m == 0:
        return SegmentPairs.from_pairs([], length)
    if distinct_episodes and eligible.shape[0] >= 2:
        first = rng.integers(0, eligible.shape[0], size=m)
        second = rng.integers(0, eligible.shape[0] - 1, size=m)
        second = second + (second >= first)  # uniform over the others
        pick = np.stack([first, second], axis=1)
    else:
        pick = rng.integers(0, eligible.shape[0], size=(m, 2))
    pos = eligible[pick]
    coin = rng.random(size=(m, 2))
    starts = episodes.starts[pos]
    n = episodes.lengths[pos]
    offset = rng.integers(0, n - length + 1).astype(np.int64)
    use_last = episodes.collided[pos] & (coin < collision_end_prob)
    offset = np.where(use_last, n - length, offset)
    s = starts + offset
    ids = episodes.ids[pos]
    return SegmentPairs(_readonly(ids[:, 0]), _readonly(s[:, 0]), _readonly(ids[:, 1]), _readonly(s[:, 1]), int(length))


# ---------------------------------------------------------------------------
# Per-transition inputs
# ---------------------------------------------------------------------------


def goal_distance_from_positions(robot_pos: object, goal: object) -> np.ndarray:
    """||robot_pos - goal|| per row, float64 (robot_pos and goal of shape (N, 2))."""
    p = np.asarray(robot_pos, dtype=np.float64)
    g = np.asarray(goal, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or g.shape != p.shape:
        raise ValueError(f"robot_pos and goal must both have shape (N, 2), got {p.shape} and {g.shape}")
    return np.hypot(p[:, 0] - g[:, 0], p[:, 1] - g[:, 1])


def goal_distance_from_observations(observations: object) -> np.ndarray:
    """Feature 0 of the first pedestrian row of each observation (the robot's
    distance to the goal before the step; it repeats in every row), float64.

    The observations are float32, so prefer :func:`goal_distance_from_positions`
    when positions are stored: mixing float32 and float64 distances can turn a
    zero progress into a tiny non-zero one and break exact-tie tests.
    """
    obs = np.asarray(observations)
    if obs.ndim != 2 or obs.shape[1] < 1:
        raise ValueError(f"observations must have shape (N, F), got {obs.shape}")
    return obs[:, 0].astype(np.float64)


def reference_danger(danger: object, collision: object, success: object, timeout: object) -> np.ndarray:
    """The reference code's danger indicator: the env's ``Danger`` info.

    Its env reports one info per step in the priority Timeout > Collision >
    ReachGoal > Danger, and the reference counts ``isinstance(info, Danger)``,
    so a step that times out, collides or reaches the goal is never a danger
    step even with clearance < 0.2 m. The dataset's raw flag (clearance < 0.2
    m over the step) is what the paper's xi_t means; this helper gives the
    reference count instead.
    """
    d = _as_1d("danger", danger).astype(bool)
    n = d.shape[0]
    other = (_as_1d("collision", collision, n).astype(bool) | _as_1d("success", success, n).astype(bool)
             | _as_1d("timeout", timeout, n).astype(bool))
    return d & ~other


@dataclass(frozen=True, slots=True, eq=False)
class StepArrays:
    """The per-transition arrays the segment features read (all length N).

    ``goal_dist_after[t]`` is the robot's distance to the goal after step t,
    ``goal_dist_before[t]`` before it. Build with :meth:`build`.
    """

    episode: np.ndarray
    collision: np.ndarray
    danger: np.ndarray
    goal_dist_before: np.ndarray
    goal_dist_after: np.ndarray

    @classmethod
    def build(cls, episode: object, collision: object, danger: object, goal_dist: object,
              initial_goal_dist: object, *, chain: bool = True) -> "StepArrays":
        """Assemble and validate the arrays.

        ``goal_dist`` is the dataset's goal distance after each step.
        ``initial_goal_dist`` is the distance before each step from an
        independent source (``goal_distance_from_positions(robot_pos_before,
        goal)`` or ``goal_distance_from_observations(observations)``). With
        ``chain=True`` (default) the distance before row t is
        ``goal_dist[t-1]`` when row t-1 is in the same episode, and
        ``initial_goal_dist[t]`` only at the first row of an episode; so a
        segment's progress is computed from one consistent source wherever
        possible. ``chain=False`` uses ``initial_goal_dist`` for every row.
        """
        ep = _as_1d("episode", episode).astype(np.int64)
        n = ep.shape[0]
        col = _as_1d("collision", collision, n).astype(bool)
        dan = _as_1d("danger", danger, n).astype(bool)
        after = _as_1d("goal_dist", goal_dist, n).astype(np.float64)
        init = _as_1d("initial_goal_dist", initial_goal_dist, n).astype(np.float64)
        before = init.copy()
        if chain and n > 1:
            same = ep[1:] == ep[:-1]
            before[1:][same] = after[:-1][same]
        if not (np.all(np.isfinite(after)) and np.all(np.isfinite(before))):
            raise ValueError("goal distances must be finite")
        return cls(_readonly(ep), _readonly(col), _readonly(dan), _readonly(before), _readonly(after))

    def __len__(self) -> int:
        return int(self.episode.shape[0])


# ---------------------------------------------------------------------------
# Segment features
# ---------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class SegmentSummary:
    """Features of one segment (see the module docstring for the definitions).

    ``progress_after_first`` of None means "same as ``progress``" (handy for
    hand-built segments).
    """

    collided: bool
    progress: float
    final_goal_dist: float
    danger_count: int
    length: int = DEFAULT_SEGMENT_LENGTH
    progress_after_first: float | None = None

    def __post_init__(self) -> None:
        _check_length(self.length)
        if not 0 <= self.danger_count <= self.length:
            raise ValueError(f"danger_count must lie in [0, {self.length}], got {self.danger_count}")

    @property
    def risk(self) -> float:
        """mu = D / L, the fraction of danger steps."""
        return self.danger_count / self.length

    @property
    def reference_progress(self) -> float:
        return self.progress if self.progress_after_first is None else self.progress_after_first


@dataclass(frozen=True, slots=True, eq=False)
class SegmentFeatures:
    """Features of M segments as arrays (shape (M,) each)."""

    collided: np.ndarray
    progress: np.ndarray
    progress_after_first: np.ndarray
    final_goal_dist: np.ndarray
    danger_count: np.ndarray
    length: np.ndarray

    def __post_init__(self) -> None:
        m = self.collided.shape[0]
        for name in ("progress", "progress_after_first", "final_goal_dist", "danger_count", "length"):
            if getattr(self, name).shape != (m,):
                raise ValueError(f"{name} must have shape ({m},)")
        if np.any(self.length < 1) or np.any(self.danger_count < 0) or np.any(self.danger_count > self.length):
            raise ValueError("need length >= 1 and 0 <= danger_count <= length")

    @classmethod
    def from_summaries(cls, summaries: Sequence[SegmentSummary]) -> "SegmentFeatures":
        def arr(f, dtype):  # type: ignore[no-untyped-def]
            return _readonly(np.array([f(s) for s in summaries], dtype=dtype))

        return cls(arr(lambda s: s.collided, bool), arr(lambda s: s.progress, np.float64),
                   arr(lambda s: s.reference_progress, np.float64), arr(lambda s: s.final_goal_dist, np.float64),
                   arr(lambda s: s.danger_count, np.int64), arr(lambda s: s.length, np.int64))

    def __len__(self) -> int:
        return int(self.collided.shape[0])

    def __getitem__(self, i: int) -> SegmentSummary:
        return SegmentSummary(bool(self.collided[i]), float(self.progress[i]), float(self.final_goal_dist[i]),
                              int(self.danger_count[i]), int(self.length[i]), float(self.progress_after_first[i]))

    @property
    def risk(self) -> np.ndarray:
        """mu = D / L per segment."""
        return self.danger_count / self.length


def segment_features(steps: StepArrays, starts: object, length: int = DEFAULT_SEGMENT_LENGTH) -> SegmentFeatures:
    """Features of the segments starting at rows ``starts`` (each ``length`` long).

    Every window must lie inside the arrays and inside one episode.
    """
    idx = window_indices(starts, length)
    m = idx.shape[0]
    if m and (idx.min() < 0 or idx.max() >= len(steps)):
        raise IndexError("a segment reaches outside the transition arrays")
    if m and np.any(steps.episode[idx] != steps.episode[idx[:, :1]]):
        raise ValueError("a segment spans two episodes")
    first, last = idx[:, 0], idx[:, -1]
    final = steps.goal_dist_after[last]
    return SegmentFeatures(
        collided=_readonly(steps.collision[idx].any(axis=1)),
        progress=_readonly(steps.goal_dist_before[first] - final),
        progress_after_first=_readonly(steps.goal_dist_after[first] - final),
        final_goal_dist=_readonly(final),
        danger_count=_readonly(steps.danger[idx].sum(axis=1).astype(np.int64)),
        length=_readonly(np.full(m, length, dtype=np.int64)),
    )


def pair_features(steps: StepArrays, pairs: SegmentPairs) -> tuple[SegmentFeatures, SegmentFeatures]:
    """Features of segment 0 and segment 1 of every pair."""
    return (segment_features(steps, pairs.start0, pairs.length), segment_features(steps, pairs.start1, pairs.length))
