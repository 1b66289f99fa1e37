"""Segment views, pair sampling and per-segment features."""
from __future__ import annotations

import numpy as np
import pytest

from splc_domain.preferences.segments import (EpisodeTable, Segment, SegmentPairs, StepArrays, gather,
                                              goal_distance_from_observations, goal_distance_from_positions,
                                              pair_features, reference_danger, sample_reference_pairs,
                                              sample_uniform_pairs, segment_features, window_indices)

pytestmark = pytest.mark.unit

L = 15


def flat_dataset(lengths: list[int], collided: set[int], first_id: int = 0) -> dict[str, np.ndarray]:
    """Episodes of the given lengths; the listed ones end in a collision."""
    episode = np.concatenate([np.full(n, first_id + e) for e, n in enumerate(lengths)])
    step = np.concatenate([np.arange(n) for n in lengths])
    collision = np.zeros(episode.shape[0], dtype=bool)
    ends = np.cumsum(lengths) - 1
    for e in collided:
        collision[ends[e]] = True
    return {"episode": episode, "step": step, "collision": collision}


def test_segment_view() -> None:
    s = Segment(episode=3, start=10)
    assert s.length == 15 and s.stop == 25 and s.last == 24
    assert np.array_equal(s.indices, np.arange(10, 25))
    assert s.as_slice() == slice(10, 25)
    with pytest.raises(ValueError):
        Segment(0, 0, 0)
    with pytest.raises(ValueError):
        Segment(0, -1)


def test_episode_table() -> None:
    d = flat_dataset([20, 5, 30], {1})
    t = EpisodeTable.from_arrays(d["episode"], d["collision"], d["step"])
    assert list(t.ids) == [0, 1, 2]
    assert list(t.starts) == [0, 20, 25]
    assert list(t.lengths) == [20, 5, 30]
    assert list(t.collided) == [False, True, False]
    assert list(t.ends) == [20, 25, 55]
    assert t.position(2) == 2


def test_episode_table_rejects_split_episodes_and_step_gaps() -> None:
    with pytest.raises(ValueError, match="contiguous"):
        EpisodeTable.from_arrays([0, 0, 1, 0], [0, 0, 0, 0])
    with pytest.raises(ValueError, match="step"):
        EpisodeTable.from_arrays([0, 0, 0], [0, 0, 0], step=[0, 1, 3])


def test_reference_pairs_use_episodes_0_mod_5_and_the_next() -> None:
    # 20 episodes of 40 steps, some collided.
    d = flat_dataset([40] * 20, {0, 6, 11})
    t = EpisodeTable.from_arrays(d["episode"], d["collision"])
    pairs = sample_reference_pairs(t, np.random.default_rng(0))
    assert len(pairs) == 4
    assert list(pairs.episode0) == [0, 5, 10, 15]
    assert list(pairs.episode1) == [1, 6, 11, 16]
    for s0, s1 in pairs:
        for s in (s0, s1):
            assert s.length == L
            assert t.starts[s.episode] <= s.start and s.stop <= t.ends[s.episode]
    # collided episodes give their last 15 steps
    assert pairs.start0[0] == t.ends[0] - L
    assert pairs.start1[1] == t.ends[6] - L
    assert pairs.start1[2] == t.ends[11] - L


def test_reference_pairs_skip_short_episodes_and_stop_at_num_pairs() -> None:
    lengths = [40] * 20
    lengths[5] = 14   # group 5: segment 0 too short
    lengths[11] = 10  # group 10: segment 1 too short
    d = flat_dataset(lengths, set())
    t = EpisodeTable.from_arrays(d["episode"], d["collision"])
    pairs = sample_reference_pairs(t, np.random.default_rng(0))
    assert list(pairs.episode0) == [0, 15]
    pairs = sample_reference_pairs(t, np.random.default_rng(0), num_pairs=1)
    assert list(pairs.episode0) == [0]


def test_reference_pairs_by_id_and_by_ordinal() -> None:
    d = flat_dataset([40] * 10, set(), first_id=2001)  # ids 2001..2010
    t = EpisodeTable.from_arrays(d["episode"], d["collision"])
    by_id = sample_reference_pairs(t, np.random.default_rng(0))
    assert list(by_id.episode0) == [2005] and list(by_id.episode1) == [2006]
    by_ord = sample_reference_pairs(t, np.random.default_rng(0), index_by="ordinal")
    assert list(by_ord.episode0) == [2001, 2006] and list(by_ord.episode1) == [2002, 2007]


def test_reference_windows_are_uniform_and_deterministic() -> None:
    d = flat_dataset([20] * 2000, set())
    t = EpisodeTable.from_arrays(d["episode"], d["collision"])
    a = sample_reference_pairs(t, np.random.default_rng(7))
    b = sample_reference_pairs(t, np.random.default_rng(7))
    assert np.array_equal(a.start0, b.start0) and np.array_equal(a.start1, b.start1)
    offsets = np.concatenate([a.start0 - t.starts[a.episode0], a.start1 - t.starts[a.episode1]])
    assert offsets.min() == 0 and offsets.max() == 20 - L
    counts = np.bincount(offsets, minlength=6)
    assert counts.min() > 0.7 * counts.mean()


def test_uniform_pairs() -> None:
    lengths = [40, 10, 30, 16, 50]
    d = flat_dataset(lengths, {2, 4})
    t = EpisodeTable.from_arrays(d["episode"], d["collision"])
    pairs = sample_uniform_pairs(t, np.random.default_rng(1), 500)
    again = sample_uniform_pairs(t, np.random.default_rng(1), 500)
    assert np.array_equal(pairs.start0, again.start0) and np.array_equal(pairs.episode1, again.episode1)
    assert len(pairs) == 500
    assert 1 not in set(pairs.episode0) | set(pairs.episode1)  # too short
    assert np.all(pairs.episode0 != pairs.episode1)
    for side in (0, 1):
        ep = pairs.episode0 if side == 0 else pairs.episode1
        s = pairs.starts(side)
        assert np.all(s >= t.starts[ep]) and np.all(s + L <= t.ends[ep])
    # full bias: collided episodes always give their collision ending
    biased = sample_uniform_pairs(t, np.random.default_rng(1), 200, collision_end_prob=1.0)
    for ep, s in ((biased.episode0, biased.start0), (biased.episode1, biased.start1)):
        hit = t.collided[ep]
        assert np.all(s[hit] == t.ends[ep[hit]] - L)
    with pytest.raises(ValueError):
        sample_uniform_pairs(EpisodeTable.from_arrays([0] * 5, [0] * 5), np.random.default_rng(0), 1)


def test_window_indices_and_gather() -> None:
    idx = window_indices([0, 5], 3)
    assert idx.tolist() == [[0, 1, 2], [5, 6, 7]]
    v = np.arange(10) * 10
    assert gather(v, [1, 7], 3).tolist() == [[10, 20, 30], [70, 80, 90]]
    with pytest.raises(IndexError):
        gather(v, [8], 3)
    p = SegmentPairs.from_pairs([(Segment(0, 0, 3), Segment(1, 5, 3))])
    assert p.index_matrix(1).tolist() == [[5, 6, 7]]


def test_goal_distance_helpers() -> None:
    pos = np.array([[0.0, 0.0], [3.0, 0.0]])
    goal = np.array([[3.0, 4.0], [3.0, 4.0]])
    assert goal_distance_from_positions(pos, goal).tolist() == [5.0, 4.0]
    obs = np.zeros((2, 78), dtype=np.float32)
    obs[:, 0] = [5.0, 4.0]
    assert goal_distance_from_observations(obs).tolist() == [5.0, 4.0]


def test_reference_danger_drops_terminal_steps() -> None:
    danger = np.array([1, 1, 1, 1, 0], dtype=bool)
    out = reference_danger(danger, [0, 1, 0, 0, 0], [0, 0, 1, 0, 0], [0, 0, 0, 1, 0])
    assert out.tolist() == [True, False, False, False, False]


def small_steps() -> StepArrays:
    # episode 0: 6 steps, robot 10 m away, moves 1 m per step; danger at steps 2 and 3.
    # episode 1: 4 steps, collides at its last step.
    after = np.array([9, 8, 7, 6, 5, 4, 7.5, 7, 7, 6.5], dtype=float)
    init = np.array([10, 99, 99, 99, 99, 99, 8, 99, 99, 99], dtype=float)  # only episode starts are read
    return StepArrays.build(episode=[0] * 6 + [1] * 4, collision=[0] * 9 + [1],
                            danger=[0, 0, 1, 1, 0, 0, 0, 1, 1, 1], goal_dist=after, initial_goal_dist=init)


def test_step_arrays_chain_goal_distances() -> None:
    s = small_steps()
    assert s.goal_dist_before.tolist() == [10, 9, 8, 7, 6, 5, 8, 7.5, 7, 7]
    direct = StepArrays.build([0, 0], [0, 0], [0, 0], [1.0, 2.0], [3.0, 4.0], chain=False)
    assert direct.goal_dist_before.tolist() == [3.0, 4.0]


def test_segment_features_definitions() -> None:
    s = small_steps()
    f = segment_features(s, [0, 2, 6], length=4)
    assert f.collided.tolist() == [False, False, True]
    # eta = distance before the first step - distance after the last step
    assert f.progress.tolist() == [10 - 6, 8 - 4, 8 - 6.5]
    # the reference's window: after the first step - after the last step
    assert f.progress_after_first.tolist() == [9 - 6, 7 - 4, 7.5 - 6.5]
    assert f.final_goal_dist.tolist() == [6, 4, 6.5]
    assert f.danger_count.tolist() == [2, 2, 3]
    assert np.allclose(f.risk, [0.5, 0.5, 0.75])
    one = f[2]
    assert one.collided and one.danger_count == 3 and one.risk == 0.75 and one.reference_progress == 1.0


def test_segment_features_reject_windows_across_episodes() -> None:
    s = small_steps()
    with pytest.raises(ValueError, match="two episodes"):
        segment_features(s, [4], length=4)
    with pytest.raises(IndexError):
        segment_features(s, [8], length=4)


def test_pair_features_follow_pairs() -> None:
    s = small_steps()
    p = SegmentPairs.from_pairs([(Segment(0, 1, 4), Segment(1, 6, 4))])
    f0, f1 = pair_features(s, p)
    assert f0.progress.tolist() == [9 - 5] and f1.collided.tolist() == [True]
