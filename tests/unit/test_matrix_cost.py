"""The Table III cost estimate of ``splc bench train``: cells and reward models add up as the matrix runs them."""
from __future__ import annotations

import dataclasses

import pytest

from services.bench.matrix_cost import cell_hours, matrix_estimate
from services.jobs.sizes import SIZES

pytestmark = pytest.mark.unit
PAPER = SIZES["paper"]


def test_a_cell_is_its_steps_and_its_episodes() -> None:
    sizes = dataclasses.replace(PAPER, rl_steps=3600, eval_every=1200, periodic_episodes=100, eval_episodes=300)
    # 3600 steps at 1/s, and (3 x 100 + 300) episodes at 1/s
    assert cell_hours(1.0, 1.0, sizes) == pytest.approx((3600 + 600) / 3600)
    assert cell_hours(2.0, 3.0, sizes) == pytest.approx((1800 + 200) / 3600)
    no_periodic = dataclasses.replace(sizes, eval_every=0)
    assert cell_hours(1.0, 1.0, no_periodic) == pytest.approx((3600 + 300) / 3600)


def test_the_matrix_is_every_cell_and_every_learned_reward() -> None:
    sizes = dataclasses.replace(PAPER, rl_steps=3600, eval_every=0, eval_episodes=1, reward_steps=7200)
    no_eval = 1e12  # episodes/s: the test episode costs nothing, the figures below are the training's
    est = matrix_estimate({"iql": 2.0, "cql": 0.5}, no_eval, {"splc": 1.0, "hpr": 2.0, "rpr": 4.0}, sizes, seeds=3)
    assert est["cells_per_hour"] == {"iql": pytest.approx(2.0), "cql": pytest.approx(0.5)}
    assert est["matrix"]["cells"] == 4 * 3 * 2
    # 12 IQL cells of half an hour, 12 CQL cells of 2 hours, rewards 2 + 1 + 0.5 hours
    assert est["matrix_hours"] == pytest.approx(6 + 24 + 3.5)
    hr_only = matrix_estimate({"iql": 2.0}, no_eval, {}, sizes, methods=("hr",), seeds=1)
    assert hr_only["matrix_hours"] == pytest.approx(0.5) and hr_only["matrix"]["reward_hours"] == {}


def test_an_algorithm_with_fewer_steps_costs_its_own_steps() -> None:
    sizes = dataclasses.replace(PAPER, rl_steps=3600, eval_every=1200, periodic_episodes=100, eval_episodes=300,
                                algo_rl_steps={"cql": 1200})
    assert cell_hours(1.0, 1.0, sizes, "cql") == pytest.approx((1200 + 100 + 300) / 3600)
    assert cell_hours(1.0, 1.0, sizes, "iql") == pytest.approx((3600 + 600) / 3600)
    est = matrix_estimate({"iql": 1.0, "cql": 1.0}, 1.0, {}, sizes, methods=("hr",), seeds=1)
    assert est["matrix"]["rl_steps"] == {"iql": 3600, "cql": 1200}


def test_rates_must_be_positive() -> None:
    with pytest.raises(ValueError, match="positive"):
        cell_hours(0.0, 1.0, PAPER)
