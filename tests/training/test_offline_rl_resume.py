"""Resume points of the offline RL loop: a stopped run continued from its point equals an unstopped one."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from adapters.learning.offline_rl import resume as rl_resume
from adapters.learning.offline_rl.resume import ResumeFile, data_fingerprint
from adapters.learning.offline_rl.synthetic import TINY, random_dataset, synthetic_input
from adapters.learning.offline_rl.registry import make_config
from adapters.learning.offline_rl.train import BestPolicy, train
from adapters.learning.stop import TrainingStopped

pytestmark = [pytest.mark.training, pytest.mark.torch_threads(2)]
STEPS = 120



def params(agent: Any) -> torch.Tensor:
    return torch.cat([p.detach().flatten() for p in agent.actor.parameters()] +
                     [p.detach().flatten() for p in agent.qf.parameters()])


def scripted_eval(policy: Any, step: int) -> dict[str, float]:
    """A stand-in for the simulator: a score that depends on the policy's weights, so the best step varies."""
    obs = np.linspace(-1, 1, 78 * 4, dtype=np.float32).reshape(4, 78)
    a = policy.act(synthetic_input(obs))
    return {"success": float(np.round(np.abs(a).mean(), 2)), "collision": 0.0}


def run(algo: str, tmp: Path, *, stop_after: int | None = None, every: int = 40, notes: list | None = None,
        config_extra: dict[str, Any] | None = None) -> tuple[Any, dict, BestPolicy, ResumeFile]:
    arrays = random_dataset(256, seed=3)
    rewards = arrays["rewards"]
    cfg = make_config(algo, **TINY, seed=5, max_steps=STEPS)
    res = ResumeFile(tmp / "resume.pt", every, {"algo": algo, **cfg.__dict__, **(config_extra or {})},
                     data_fingerprint(arrays, rewards), on_load=lambda s, n: (notes if notes is not None else []).append((s, n)))
    done: list[int] = []
    best = BestPolicy()
    agent, hist = train(algo, arrays, rewards, cfg, progress=lambda s, r: done.append(s) if "eval" not in r else None,
                        evaluate=scripted_eval, eval_every=30, log_every=10, best=best, resume=res,
                        should_stop=(lambda: stop_after is not None and bool(done) and done[-1] >= stop_after))
    return agent, hist, best, res


@pytest.mark.parametrize("algo", ["iql", "cql", "td3bc"])
def test_a_stopped_training_continued_from_its_point_is_bit_identical(algo: str, tmp_path: Path) -> None:
    whole, whole_hist, whole_best, _ = run(algo, tmp_path / "whole")
    with pytest.raises(TrainingStopped):
        run(algo, tmp_path / "cut", stop_after=90)
    notes: list = []
    cont, cont_hist, cont_best, res = run(algo, tmp_path / "cut", notes=notes)
    # asked to stop after step 90, it trains on to its next log step (100) and keeps a point there, not at 80
    assert notes == [(100, "")] and res.resumed_from == 100
    assert torch.equal(params(whole), params(cont))
    strip = lambda h: [{k: v for k, v in r.items() if k not in ("time_s", "steps_per_s")} for r in h]
    assert strip(cont_hist["train"]) == strip(whole_hist["train"]) and cont_hist["eval"] == whole_hist["eval"]
    assert cont_best.step == whole_best.step and cont_best.record == whole_best.record
    assert all(torch.equal(a, b) for a, b in zip(cont_best.state["actor"].values(), whole_best.state["actor"].values()))


def test_a_point_of_another_config_or_data_is_not_used_and_says_why(tmp_path: Path) -> None:
    with pytest.raises(TrainingStopped):
        run("iql", tmp_path, stop_after=50)
    notes: list = []
    _, hist, _, res = run("iql", tmp_path, notes=notes, config_extra={"eval_episodes": 99})
    assert res.resumed_from == 0 and "another config (eval_episodes)" in notes[0][1]
    assert [r["step"] for r in hist["train"]][0] == 10  # started over

    arrays = random_dataset(256, seed=3)
    point, why = rl_resume.load(tmp_path / "resume.pt", res.config, data_fingerprint(arrays, arrays["rewards"] + 1))
    assert point is None and "other data" in why


def test_an_unreadable_point_is_reported_and_training_starts_over(tmp_path: Path) -> None:
    (tmp_path / "resume.pt").write_bytes(b"not a torch file")
    notes: list = []
    _, hist, _, res = run("td3bc", tmp_path, notes=notes)
    assert res.resumed_from == 0 and notes[0][1].startswith("unreadable resume point")
    assert hist["train"][-1]["step"] == STEPS


def test_a_finished_training_started_again_trains_nothing_and_returns_the_same(tmp_path: Path) -> None:
    """The last step's point: a job started again after its end (a driver died before it logged the step)."""
    whole, whole_hist, whole_best, _ = run("iql", tmp_path)
    notes: list = []
    again, hist, best, res = run("iql", tmp_path, notes=notes)
    assert notes == [(STEPS, "")] and res.resumed_from == STEPS
    assert torch.equal(params(whole), params(again)) and hist == whole_hist
    assert best.step == whole_best.step and best.record == whole_best.record
