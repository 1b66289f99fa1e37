"""``splc pipeline``'s profiles: the paper's sizes, and what each reward step is asked to do."""
from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

from services import pipeline
from services.pipeline import SIZES, Run, shared_data

pytestmark = pytest.mark.unit


def test_the_paper_profile_has_the_paper_sizes() -> None:
    paper = SIZES["paper"]
    assert (paper.transitions, paper.queries, paper.reward_steps, paper.reward_batch, paper.rl_steps) == (
        500_000, 2000, 10_000, 256, 100_000)
    assert paper.eval_episodes == 500 and paper.keep_best and (paper.reward_validation, paper.reward_patience) == (0.1, 20)
    quick = SIZES["quick"]
    assert quick.eval_episodes == 500 and (quick.reward_validation, quick.reward_patience) == (0.0, 0)  # the measured 90.8% recipe
    assert {s.reward_action_frame for s in SIZES.values()} == {"world"}


def test_each_reward_step_gets_the_profile_settings(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import services.collect
    import services.label
    import services.learning_jobs

    calls: dict[str, list[dict[str, Any]]] = {"reward": [], "relabel": []}

    def finished(out: Path) -> SimpleNamespace:
        return SimpleNamespace(outputs={"model": str(out / "reward_model.pt")}, metrics={})

    monkeypatch.setattr(services.collect, "collect", lambda world, n, out, progress: {"transitions": n})
    monkeypatch.setattr(services.label, "label", lambda dataset, ls, n, out, seed: {"queries": n})
    monkeypatch.setattr(services.learning_jobs, "train_reward",
                        lambda labels, out, method, dataset, **kw: calls["reward"].append({"method": method, **kw}) or finished(out))
    monkeypatch.setattr(services.learning_jobs, "relabel",
                        lambda dataset, out, column, model=None, **kw: calls["relabel"].append({"column": column, **kw}) or finished(out))
    run = Run(tmp_path, resume=False, say=lambda _: None)
    shared_data(run, SIZES["paper"], "reference", ["splc", "hr"], seed=3)
    (reward,) = calls["reward"]
    assert reward == {"method": "splc", "steps": 10_000, "ensemble": 1, "batch_size": 256, "validation_fraction": 0.1,
                      "action_frame": "world", "patience": 20, "seed": 3, "device": "cpu"}
    assert sorted(c["column"] for c in calls["relabel"]) == ["hr", "splc"]
    assert [c.get("normalise") for c in calls["relabel"] if c["column"] == "splc"] == [pipeline.REWARD_NORMALISATION]
