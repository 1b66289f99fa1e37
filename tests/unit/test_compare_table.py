"""Table III aggregation of ``splc compare``: means and 95% intervals over seeds."""
from __future__ import annotations

import math

import pytest

from services.jobs.compare import CompareSpec
from services.report import aggregate, mean_ci95, table_markdown

pytestmark = pytest.mark.unit


def test_ci_is_students_t_over_seeds() -> None:
    mean, half = mean_ci95([0.90, 0.92, 0.94])
    assert mean == pytest.approx(0.92)
    assert half == pytest.approx(4.302653 * 0.02 / math.sqrt(3), rel=1e-5)  # t(0.975, 2) * s / sqrt(n)


def test_one_seed_has_no_interval_and_missing_values_are_left_out() -> None:
    assert mean_ci95([0.5])[0] == 0.5 and math.isnan(mean_ci95([0.5])[1])
    assert mean_ci95([None, float("nan"), 0.25])[0] == 0.25
    assert all(math.isnan(v) for v in mean_ci95([]))


def _cell(method: str, algo: str, seed: int, success: float) -> dict:
    label = f"{method.upper()}-{algo.upper()}"
    return {"method": method, "algo": algo, "seed": seed, "label": label,
            "eval": {"success": success, "collision": 1 - success, "timeout": 0.0, "nav_time_s": 11.0 + seed,
                     "discomfort": 0.01, "min_separation_m": 0.3}}


def test_rows_group_by_method_and_carry_the_papers_figures() -> None:
    rows = aggregate([_cell("splc", "iql", 0, 0.9), _cell("splc", "iql", 1, 0.8), _cell("hr", "iql", 0, 0.7)])
    by = {r["method"]: r for r in rows}
    assert by["SPLC-IQL"]["n"] == 2 and by["SPLC-IQL"]["success"] == pytest.approx(0.85)
    assert by["SPLC-IQL"]["paper"]["success"] == pytest.approx(0.946) and by["HR-IQL"]["paper"]["success"] == pytest.approx(0.934)
    assert math.isnan(by["HR-IQL"]["success_ci95"])
    md = table_markdown(rows, {"splc": {"auc_collision_vs_goal": 0.9}}, None)
    assert "| SPLC-IQL | 2 | 85.0% ± " in md and "94.6%" in md and "0.900" in md
    # HR is handcrafted: no held-out accuracy, shown as "-" rather than "nan"
    md = table_markdown(rows, {"hr": {"auc_collision_vs_goal": 0.8, "heldout_accuracy": float("nan")}}, None)
    assert "| HR | - | 0.800 |" in md and "nan" not in md



def test_the_table_shows_discomfort_and_separation_with_their_intervals() -> None:
    cells = [_cell("splc", "iql", 0, 0.9), _cell("splc", "iql", 1, 0.8), _cell("hr", "iql", 0, 0.7)]
    cells[1]["eval"] |= {"discomfort": 0.03, "min_separation_m": 0.5}
    behaviour = {"success": 0.75, "collision": 0.25, "timeout": 0.0, "nav_time_s": 11.7, "discomfort": 0.2,
                 "min_separation_m": 0.05}
    md = table_markdown(aggregate(cells), {}, behaviour)
    head, _, *lines = md.splitlines()
    assert "| discomfort | min sep. (m) |" in head
    splc = next(line for line in lines if line.startswith("| SPLC-IQL"))
    t = 12.706205  # t(0.975, 1 dof); s / sqrt(2) is 0.01 for (0.01, 0.03) and 0.1 for (0.3, 0.5)
    assert f"| 0.020 ± {t * 0.01:.3f} | 0.400 ± {t * 0.1:.3f} |" in splc
    assert "| 0.010 | 0.300 | 93.4%" in next(line for line in lines if line.startswith("| HR-IQL"))  # one seed: no ±
    assert "| 11.70 | 0.200 | 0.050 | 76.2%" in next(line for line in lines if line.startswith("| behaviour"))


@pytest.mark.parametrize("kwargs, field", [({"methods": ("splc", "xyz")}, "methods"), ({"algos": ()}, "algos"),
                                           ({"seeds": (1, 1)}, "seeds"), ({"workers": 0}, "workers"),
                                           ({"method_seeds": {"hpr": ()}}, r"method_seeds\[hpr\]"),
                                           ({"method_seeds": {"human": (0,)}}, "method_seeds: .*human.* not among")])
def test_bad_specs_name_the_field(kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        CompareSpec(**kwargs)


def test_algo_rl_steps_on_the_command_line(capsys: pytest.CaptureFixture[str]) -> None:
    from services.cli.main import build_parser

    args = build_parser().parse_args(["compare", "--algo-rl-steps", "cql=25000, td3bc=50000"])
    assert args.algo_rl_steps == {"cql": 25_000, "td3bc": 50_000}
    for bad in ("cql", "cql=0", "cql=1e4", "cql=1,cql=2"):
        with pytest.raises(SystemExit) as caught:
            build_parser().parse_args(["compare", "--algo-rl-steps", bad])
        assert caught.value.code == 2 and ("give ALGO=STEPS" in (err := capsys.readouterr().err) or "twice" in err)


def test_a_method_may_have_its_own_seeds(capsys: pytest.CaptureFixture[str]) -> None:
    from services.cli.main import build_parser

    spec = CompareSpec(methods=("hr", "hpr", "splc"), seeds=(0, 1, 2), method_seeds={"hpr": (0,)})
    assert [spec.seeds_of(m) for m in spec.methods] == [(0, 1, 2), (0,), (0, 1, 2)]
    args = build_parser().parse_args(["compare", "--method-seeds", "hpr=0, rpr=1/2"])
    assert args.method_seeds == {"hpr": (0,), "rpr": (1, 2)}
    assert build_parser().parse_args(["compare"]).method_seeds is None  # CompareSpec's default: none
    with pytest.raises(SystemExit) as caught:
        build_parser().parse_args(["compare", "--method-seeds", "hpr=a"])
    assert caught.value.code == 2 and "METHOD=SEED" in capsys.readouterr().err


def test_a_refused_setting_is_named_by_its_flag(capsys: pytest.CaptureFixture[str]) -> None:
    from services.cli.main import main

    for argv, flag in ((["--algo-rl-steps", "xyz=5"], "algo_rl_steps (--algo-rl-steps): {'xyz': 5}"),
                       (["--methods", "hr", "--method-seeds", "hr=1/1"], "method_seeds[hr] (--method-seeds hr): need distinct seeds"),
                       (["--methods", "hr", "--method-seeds", "rpr=0"], "method_seeds (--method-seeds): ['rpr'] not among the methods"),
                       (["--algos", "ppo"], "algos (--algos): ['ppo'] not in"),
                       # a size no run could finish is refused before any step runs, named by the flag the user typed
                       (["--episodes", "0"], "eval_episodes (--episodes): must be >= 1, got 0"),
                       (["--rl-steps", "0"], "rl_steps (--rl-steps): must be >= 1, got 0"),
                       (["--encoder", "mlp", "--resume-every", "-1"], "resume_every (--resume-every): must be >= 0, got -1"),
                       (["--threads", "-1"], "threads (--threads): must be >= 0, got -1")):
        assert main(["compare", *argv]) == 2
        assert flag in capsys.readouterr().err


def test_splc_against_each_baseline_is_paired_by_seed() -> None:
    from services.report import paired_differences, pairs_markdown

    cells = [_cell("splc", "iql", 0, 0.96), _cell("splc", "iql", 1, 0.99), _cell("splc", "iql", 2, 0.98),
             _cell("hr", "iql", 0, 0.99), _cell("hr", "iql", 1, 0.98), _cell("hr", "iql", 2, 0.97),
             _cell("splc", "cql", 0, 0.95), _cell("splc", "cql", 1, 0.96), _cell("hr", "cql", 0, 0.40),
             _cell("hr", "cql", 1, 0.35), _cell("hr", "cql", 2, 0.30),  # seed 2 has no SPLC-CQL cell: not paired
             _cell("hpr", "iql", 0, 0.90)]
    pairs = {(p["algo"], p["baseline"]): p for p in paired_differences(cells)}
    assert set(pairs) == {("iql", "hr"), ("cql", "hr"), ("iql", "hpr")}  # no RPR cell, no HPR-CQL cell: no pair
    iql = pairs[("iql", "hr")]
    assert iql["seeds"] == [0, 1, 2] and iql["differences"] == pytest.approx([-0.03, 0.01, 0.01])
    assert iql["mean"] == pytest.approx(-1 / 300)
    assert iql["ci95"] == pytest.approx(4.302653 * 0.023094011 / math.sqrt(3), rel=1e-5)
    assert iql["verdict"] == "undecided"  # the interval holds zero
    cql = pairs[("cql", "hr")]
    assert cql["seeds"] == [0, 1] and cql["mean"] == pytest.approx(0.58) and cql["verdict"] == "ahead"
    assert pairs[("iql", "hpr")]["verdict"] == "undecided" and math.isnan(pairs[("iql", "hpr")]["ci95"])  # one seed
    # behind: every seed below, tightly
    behind = paired_differences([_cell("splc", "td3bc", s, 0.80 + 0.001 * s) for s in range(3)]
                                + [_cell("hr", "td3bc", s, 0.90) for s in range(3)])
    assert [p["verdict"] for p in behind] == ["behind"]
    md = pairs_markdown(list(pairs.values()))
    assert "| SPLC vs HR | IQL | 0, 1, 2 | -3.0, +1.0, +1.0 | -0.3 ± " in md and "| +58.0 ± " in md
    assert "| SPLC vs HPR | IQL | 0 | +6.0 | +6.0 | undecided |" in md
    assert pairs_markdown([]) == ""
