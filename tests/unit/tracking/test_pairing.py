"""Legs -> people, and the robot -> odom transform."""
from __future__ import annotations

import math

import numpy as np
import pytest

from splc_domain.tracking import ObsKind, claim_legs, pair_legs, people_from_legs, to_odom

pytestmark = pytest.mark.unit


def test_two_legs_within_range_are_one_person_at_their_midpoint() -> None:
    legs = np.array([[1.0, 0.1], [1.0, -0.1]])
    people = people_from_legs(legs, np.zeros((0, 2)), 0.7)
    assert [p.kind for p in people] == [ObsKind.PAIR]
    np.testing.assert_allclose(people[0].position, [1.0, 0.0])


def test_legs_too_far_apart_are_two_single_leg_observations() -> None:
    legs = np.array([[1.0, 0.0], [1.0, 0.9]])
    people = people_from_legs(legs, np.zeros((0, 2)), 0.7)
    assert sorted(p.kind.name for p in people) == ["SINGLE", "SINGLE"]


def test_blobs_are_people_and_single_leftover_legs_are_singles() -> None:
    legs = np.array([[1.0, 0.1], [1.0, -0.1], [3.0, 0.0]])
    people = people_from_legs(legs, np.array([[0.0, 2.0]]), 0.7)
    kinds = {p.kind: p.position.tolist() for p in people}
    assert kinds == {ObsKind.PAIR: [1.0, 0.0], ObsKind.BLOB: [0.0, 2.0], ObsKind.SINGLE: [3.0, 0.0]}


def test_side_by_side_people_are_not_paired_across_their_inner_legs() -> None:
    # Person A legs at y = 0.0 / 0.35, person B at 0.6 / 0.95: the inner pair
    # (0.35, 0.6) is the closest, but the own-leg pairs cost less in total.
    legs = np.array([[1.0, 0.0], [1.0, 0.35], [1.0, 0.6], [1.0, 0.95]])
    pairs, single = pair_legs(legs, 0.7)
    assert sorted(pairs) == [(0, 1), (2, 3)] and single == []


def test_legs_claimed_by_different_tracks_are_not_paired() -> None:
    legs = np.array([[1.0, 0.0], [1.0, 0.5]])  # one visible leg of each of two people
    tracks = np.array([[1.0, -0.1], [1.0, 0.6]])
    owners = claim_legs(legs, tracks, 0.45)
    assert owners.tolist() == [0, 1]
    assert pair_legs(legs, 0.7, owners) == ([], [0, 1])
    assert pair_legs(legs, 0.7) == ([(0, 1)], [])  # unguided, they would make a phantom person
    assert claim_legs(legs, np.array([[5.0, 5.0]]), 0.45).tolist() == [-1, -1]


def test_a_leg_pairs_with_a_fragment_of_its_half_hidden_partner() -> None:
    legs = np.array([[2.0, 0.0]])
    people = people_from_legs(legs, np.zeros((0, 2)), 0.7, np.array([[2.1, 0.25], [4.0, 0.0]]), 0.5)
    assert [p.kind for p in people] == [ObsKind.PAIR]
    np.testing.assert_allclose(people[0].position, [2.05, 0.125])
    # Fragments alone are never people, and are ignored when disabled.
    assert people_from_legs(np.zeros((0, 2)), np.zeros((0, 2)), 0.7, np.array([[1.0, 1.0]]), 0.5) == []
    assert [p.kind for p in people_from_legs(legs, np.zeros((0, 2)), 0.7, np.array([[2.1, 0.25]]), 0.0)] == [ObsKind.SINGLE]


def test_large_groups_fall_back_to_greedy_pairing_and_still_pair_everyone() -> None:
    legs = np.array([[0.1 * k, 0.0] for k in range(10)])  # ten legs in a row, one connected group
    pairs, single = pair_legs(legs, 0.7)
    assert len(pairs) == 5 and single == []


def test_to_odom_rotates_then_translates() -> None:
    pose = (1.0, 2.0, math.pi / 2)  # robot at (1, 2) facing +y
    np.testing.assert_allclose(to_odom(np.array([[1.0, 0.0], [0.0, 1.0]]), pose), [[1.0, 3.0], [0.0, 2.0]], atol=1e-12)
    with pytest.raises(ValueError, match="robot_pose"):
        to_odom(np.zeros((1, 2)), (0.0, float("nan"), 0.0))


def test_a_leg_does_not_take_a_fragment_claimed_by_another_track() -> None:
    legs, frags = np.array([[2.0, 0.0]]), np.array([[2.0, 0.4]])
    tracks = np.array([[2.0, -0.1], [2.0, 0.5]])
    people = people_from_legs(legs, np.zeros((0, 2)), 0.7, frags, 0.5,
                              claim_legs(legs, tracks, 0.45), claim_legs(frags, tracks, 0.45))
    assert [p.kind for p in people] == [ObsKind.SINGLE]
