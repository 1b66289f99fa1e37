"""Fewer pedestrians than rows: the missing rows are marked absent (radius 0), and ``present_rows`` finds them."""
from __future__ import annotations

import numpy as np
import pytest

from splc_domain.control import FEATURES, PED_RADIUS_FEATURE, observation_for_policy, present_rows

pytestmark = pytest.mark.unit


def _obs(n: int) -> np.ndarray:
    rng = np.random.default_rng(n)
    peds = rng.uniform(-3, 3, (n, 2))
    return observation_for_policy((0.0, -4.0), (0.1, 0.5), 0.0, (0.0, 4.0), peds, rng.normal(0, 0.5, (n, 2)),
                                  "holonomic", num_peds=6, radius=0.3, ped_radius=0.3)


@pytest.mark.parametrize("n", [0, 1, 4, 6, 9])
def test_rows_past_the_pedestrians_are_absent(n: int) -> None:
    obs = _obs(n)
    rows = obs.reshape(6, FEATURES)
    present = present_rows(obs, 6)
    assert present.tolist() == [True] * min(n, 6) + [False] * (6 - min(n, 6))
    assert np.all(rows[~present, PED_RADIUS_FEATURE] == 0.0)
    assert np.allclose(rows[~present, 12], 0.3)  # r + r1 is the robot's radius alone
    assert np.allclose(rows[present, PED_RADIUS_FEATURE], 0.3) and np.allclose(rows[present, 12], 0.6)


def test_present_rows_works_on_batches() -> None:
    batch = np.stack([_obs(6), _obs(2)])
    assert present_rows(batch, 6).sum(axis=1).tolist() == [6, 2]
