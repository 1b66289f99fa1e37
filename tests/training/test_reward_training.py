"""Reward training: learning a synthetic preference, mixup, determinism, persistence, config."""
from __future__ import annotations

from dataclasses import replace
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import torch

from splc_domain.learning.queries import PreferenceQueries, split_indices
from adapters.learning.reward_models import Ensemble, MLPReward, PreferenceTransformer
from adapters.learning.reward_training import (RewardTrainConfig, _mix, evaluate_reward, load_reward_model,
                                               permute_rows, save_reward_model, train_reward)

pytestmark = [pytest.mark.training, pytest.mark.torch_threads(1)]


OBS, ACT, L = 6, 2, 8


def synthetic(m: int = 400, seed: int = 0, neutral: int = 0) -> PreferenceQueries:
    """Segment preferred when its mean of obs feature 0 is larger (soft labels 0.9/0.1);
    ``neutral`` extra queries are exact ties (0.5/0.5)."""
    rng = np.random.default_rng(seed)
    total = m + neutral
    obs0 = rng.standard_normal((total, L, OBS)).astype(np.float32)
    obs1 = rng.standard_normal((total, L, OBS)).astype(np.float32)
    obs0[:, :, 0] += rng.standard_normal((total, 1))
    obs1[:, :, 0] += rng.standard_normal((total, 1))
    p1 = np.where(obs1[:, :, 0].mean(1) > obs0[:, :, 0].mean(1), 0.9, 0.1)
    p1[m:] = 0.5
    act = rng.uniform(-1, 1, (2, total, L, ACT)).astype(np.float32)
    return PreferenceQueries(obs0, obs1, act[0], act[1], np.broadcast_to(np.arange(L), (total, L)),
                             np.stack([1 - p1, p1], axis=1))


def small_pt(**kw: object) -> RewardTrainConfig:
    base = dict(model="pt", ensemble=1, embed_dim=32, heads=4, layers=1, max_len=20, lr=3e-3, batch_size=64,
                steps=120, log_every=40, seed=0)
    return RewardTrainConfig(**{**base, **kw})  # type: ignore[arg-type]


def small_mlp(**kw: object) -> RewardTrainConfig:
    base = dict(model="mlp", ensemble=1, mlp_hidden=32, lr=3e-3, batch_size=64, steps=250, log_every=50, seed=0,
                optimizer="adam")
    return RewardTrainConfig(**{**base, **kw})  # type: ignore[arg-type]


def test_pt_learns_a_synthetic_preference() -> None:
    calls: list[tuple[int, float, float]] = []
    model, report = train_reward(small_pt(), synthetic(), progress=lambda s, l, a: calls.append((s, l, a)))
    assert isinstance(model, Ensemble) and isinstance(model.members[0], PreferenceTransformer)
    assert not model.training
    assert [c[0] for c in calls] == [40, 80, 120]
    assert calls[-1][1] < calls[0][1]
    assert report["counts"] == {"queries": 400, "train": 360, "validation": 0, "heldout": 40, "train_non_neutral": 360,
                                "heldout_non_neutral": 40, "zero_weight": 0, "segment_length": L}
    assert report["heldout_accuracy"] >= 0.85, report
    assert report["train_accuracy"] >= 0.85
    assert report["steps"] == 120 and report["steps_per_s"] > 0 and report["seed"] == 0
    assert report["config"]["model"] == "pt" and len(report["history"]) == 3


def test_mlp_learns_a_synthetic_preference() -> None:
    model, report = train_reward(small_mlp(ensemble=2), synthetic())
    assert isinstance(model.members[1], MLPReward)
    assert report["heldout_accuracy"] >= 0.85, report
    assert len(report["heldout_member_accuracy"]) == 2


def test_mixup_mixes_inputs_and_labels() -> None:
    q = synthetic(m=16)
    b = {k: torch.as_tensor(getattr(q, k)) for k in ("obs0", "obs1", "act0", "act1", "timesteps", "y")}
    b["weight"] = torch.ones(16)
    perm = torch.as_tensor(np.random.default_rng(3).permutation(16))
    mixed = _mix(b, 0.3, perm)
    torch.testing.assert_close(mixed["obs0"], 0.3 * b["obs0"] + 0.7 * b["obs0"][perm])
    torch.testing.assert_close(mixed["act1"], 0.3 * b["act1"] + 0.7 * b["act1"][perm])
    assert torch.equal(mixed["timesteps"], b["timesteps"])
    y = mixed["y"]
    assert torch.all((y >= 0) & (y <= 1))
    torch.testing.assert_close(y.sum(dim=1), torch.ones(16))
    assert not torch.equal(y, b["y"])      # some labels really mix (0.9 with 0.1 gives 0.34 / 0.66)


def test_mixup_training_still_learns() -> None:
    _, report = train_reward(small_mlp(mixup=True, mixup_alpha=0.5), synthetic())
    assert report["heldout_accuracy"] >= 0.8, report
    assert report["config"]["mixup"] is True


def test_same_seed_gives_identical_parameters_and_other_seed_does_not() -> None:
    cfg = small_pt(ensemble=2, steps=15, mixup=True, log_every=5)
    data = synthetic(m=120)
    a, ra = train_reward(cfg, data)
    b, rb = train_reward(cfg, data)
    c, _ = train_reward(replace(cfg, seed=1), data)
    for (name, pa), pb in zip(a.state_dict().items(), b.state_dict().values()):
        assert torch.equal(pa, pb), name
    assert ra["history"] == rb["history"]
    assert any(not torch.equal(pa, pc) for pa, pc in zip(a.state_dict().values(), c.state_dict().values()))
    # members are independent (own init, own minibatch stream)
    m0, m1 = a.members[0].state_dict(), a.members[1].state_dict()
    assert not torch.equal(m0["reward.weight"], m1["reward.weight"])


def test_training_leaves_the_callers_rng_alone() -> None:
    torch.manual_seed(123)
    expected = torch.rand(3)
    torch.manual_seed(123)
    train_reward(small_mlp(steps=3), synthetic(m=40))
    assert torch.equal(torch.rand(3), expected)


def test_save_load_round_trip_gives_identical_predictions(tmp_path: Path) -> None:
    cfg = small_pt(ensemble=2, steps=10, aggregation="mean_tanh")
    data = synthetic(m=60)
    model, report = train_reward(cfg, data)
    path = save_reward_model(tmp_path / "sub" / "reward.pt", model, cfg, report)
    blob = torch.load(path, weights_only=True)          # plain data only, no pickled classes
    assert blob["format"] == "splc-reward-model/1"
    loaded, cfg2, report2 = load_reward_model(path)
    assert cfg2 == cfg and report2 == report and not loaded.training
    obs = torch.as_tensor(data.obs0[:7])
    act = torch.as_tensor(data.act0[:7])
    ts = torch.as_tensor(data.timesteps[:7])
    with torch.inference_mode():
        for got, want in zip(loaded(obs, act, ts), model(obs, act, ts)):
            assert torch.equal(got, want)
    assert evaluate_reward(loaded, data)["accuracy"] == evaluate_reward(model, data)["accuracy"]


def test_load_rejects_foreign_files(tmp_path: Path) -> None:
    torch.save({"format": "something-else"}, tmp_path / "x.pt")
    with pytest.raises(ValueError, match="not a splc-reward-model"):
        load_reward_model(tmp_path / "x.pt")


def test_neutral_zero_weight_counts_exact_ties_and_accuracy_skips_them() -> None:
    data = synthetic(m=80, neutral=20)
    _, keep = train_reward(small_mlp(steps=5), data)
    _, zero = train_reward(small_mlp(steps=5, neutral="zero_weight"), data)
    assert keep["counts"]["zero_weight"] == 0 and zero["counts"]["zero_weight"] == 20
    c = zero["counts"]
    assert c["train_non_neutral"] + c["heldout_non_neutral"] == 80
    ev = evaluate_reward(train_reward(small_mlp(steps=5), data)[0], data)
    assert ev["non_neutral"] == 80 and ev["queries"] == 100


def test_early_stop_on_training_accuracy() -> None:
    _, report = train_reward(small_mlp(steps=2000, log_every=20, early_stop_accuracy=0.9), synthetic())
    assert report["early_stopped"] and report["steps"] < 2000


def test_permute_rows_reorders_whole_rows_the_same_at_every_step() -> None:
    b, length, n, f = 50, 4, 3, 2
    # row k of segment i holds the value 10 * k + step + 1000 * i in both of its features
    obs = (10 * np.arange(n)[None, None, :, None] + np.arange(length)[None, :, None, None]
           + 1000 * np.arange(b)[:, None, None, None]) * np.ones((b, length, n, f))
    out = permute_rows(torch.as_tensor(obs.reshape(b, length, n * f), dtype=torch.float32), f,
                       np.random.default_rng(0)).numpy().reshape(b, length, n, f)
    rows = (out[:, :, :, 0] - np.arange(length)[None, :, None] - 1000 * np.arange(b)[:, None, None]) / 10
    assert np.array_equal(out[..., 0], out[..., 1])                     # a row moves as a whole
    assert (rows == rows[:, :1]).all()                                  # one order for all steps of a segment
    assert all(sorted(r) == list(range(n)) for r in rows[:, 0].astype(int).tolist())  # a permutation
    assert len({tuple(r) for r in rows[:, 0].astype(int).tolist()}) > 1  # segments get different orders


def row_invariant(m: int = 400, seed: int = 0) -> PreferenceQueries:
    """Observations of 2 rows x 3 features; the preferred segment has the larger mean over steps of
    the rows' feature-0 sum, so the label does not depend on row order."""
    q = synthetic(m, seed)
    score = lambda o: (o[:, :, 0] + o[:, :, 3]).mean(1)  # noqa: E731
    p1 = np.where(score(q.obs1) > score(q.obs0), 0.9, 0.1)
    return PreferenceQueries(q.obs0, q.obs1, q.act0, q.act1, q.timesteps, np.stack([1 - p1, p1], axis=1))


def test_row_permutation_training_learns_a_row_invariant_preference() -> None:
    _, report = train_reward(small_mlp(permute_peds=True, ped_features=3), row_invariant())
    assert report["heldout_accuracy"] >= 0.85, report
    with pytest.raises(ValueError, match="ped_features"):
        train_reward(small_mlp(permute_peds=True, ped_features=4, steps=1), row_invariant(m=20))


def test_validation_split_picks_the_best_logged_state() -> None:
    data = synthetic()
    cfg = small_mlp(steps=200, log_every=20, validation_fraction=0.25, selection="validation")
    model, report = train_reward(cfg, data)
    c = report["counts"]
    assert (c["train"], c["validation"], c["heldout"]) == (270, 90, 40)
    logged = {int(h[0]): (h[3], h[4]) for h in report["history"]}
    assert len(logged) == 10 and report["selected_step"] in logged
    best_acc = max(a for a, _ in logged.values())
    assert report["validation_accuracy"] == best_acc == logged[report["selected_step"]][0]
    # the returned model is the selected state: it scores the validation queries as reported
    train_idx, _ = split_indices(len(data), cfg.heldout_fraction, cfg.seed)
    _, val_pos = split_indices(len(train_idx), cfg.validation_fraction, cfg.seed + 1)
    ev = evaluate_reward(model, data.take(train_idx[val_pos]))
    assert ev["accuracy"] == report["validation_accuracy"]
    assert abs(ev["loss"] - report["validation_loss"]) < 1e-6


def test_split_is_seeded_and_disjoint() -> None:
    tr, ho = split_indices(100, 0.1, seed=4)
    tr2, ho2 = split_indices(100, 0.1, seed=4)
    assert np.array_equal(ho, ho2) and len(ho) == 10 and len(tr) == 90
    assert not set(tr) & set(ho) and set(tr) | set(ho) == set(range(100))
    assert not np.array_equal(split_indices(100, 0.1, seed=5)[1], ho)


def test_config_defaults_are_table_ii_and_bad_values_fail() -> None:
    cfg = RewardTrainConfig()
    assert (cfg.lr, cfg.weight_decay, cfg.batch_size, cfg.steps, cfg.dropout, cfg.optimizer) == (
        1e-4, 1e-4, 256, 10_000, 0.1, "adamw")
    assert (cfg.embed_dim, cfg.heads, cfg.layers, cfg.max_len, cfg.aggregation) == (256, 4, 1, 100, "weighted_sum")
    ref = RewardTrainConfig.reference()
    assert (ref.optimizer, ref.lr, ref.batch_size, ref.steps, ref.aggregation, ref.neutral) == (
        "adam", 5e-5, 64, 40, "mean_tanh", "zero_weight")
    assert RewardTrainConfig.rpr().mixup and RewardTrainConfig.hpr().model == "mlp"
    assert RewardTrainConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match="batch_size"):
        RewardTrainConfig(batch_size=0)
    with pytest.raises(ValueError, match="embed_dim"):
        RewardTrainConfig(embed_dim=30, heads=4)
    with pytest.raises(ValueError, match="model"):
        RewardTrainConfig(model="cnn")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="unknown"):
        RewardTrainConfig.from_dict({"lr": 1.0, "nope": 1})
    with pytest.raises(ValueError, match="validation_fraction"):
        RewardTrainConfig(validation_fraction=1.0)
    with pytest.raises(ValueError, match="ped_features"):
        RewardTrainConfig(ped_features=0)


def test_queries_validate_shapes_and_labels() -> None:
    q = synthetic(m=10)
    with pytest.raises(ValueError, match="y must be"):
        PreferenceQueries(q.obs0, q.obs1, q.act0, q.act1, q.timesteps, q.y * 2)
    with pytest.raises(ValueError, match="obs1"):
        PreferenceQueries(q.obs0, q.obs1[:, :4], q.act0, q.act1, q.timesteps, q.y)
    as_dict = {"obs0": q.obs0, "obs1": q.obs1, "act0": q.act0, "act1": q.act1, "timesteps": q.timesteps, "y": q.y}
    assert len(PreferenceQueries.from_mapping(as_dict)) == 10


class _Killed(Exception):
    pass


def _kill_at(step: int):  # type: ignore[no-untyped-def]
    def progress(s: int, loss: float, acc: float) -> None:
        if s == step:
            raise _Killed  # as if the process died right after this log step
    return progress


@pytest.mark.parametrize("cfg", [small_pt(steps=90, log_every=10, validation_fraction=0.2, selection="validation", ensemble=2),
                                 small_mlp(steps=60, log_every=10, mixup=True, permute_peds=True, ped_features=3)],
                         ids=["pt-dropout-validation-ensemble", "mlp-mixup-permute"])
def test_an_interrupted_training_resumes_bit_identically(tmp_path: Path, cfg: RewardTrainConfig) -> None:
    data = synthetic(200)
    straight, report = train_reward(cfg, data)
    point = tmp_path / "resume.pt"
    with pytest.raises(_Killed):
        train_reward(cfg, data, _kill_at(50), resume=point, resume_every=20)  # last point written at step 40
    resumed, rreport = train_reward(cfg, data, resume=point, resume_every=20)
    assert rreport["resumed_from_step"] == 40 and rreport["resume_note"] == ""
    assert report["resumed_from_step"] == 0
    for a, b in zip(straight.state_dict().values(), resumed.state_dict().values()):
        assert torch.equal(a, b)
    for key in ("history", "selected_step", "heldout_accuracy", "heldout_loss", "train_loss", "steps"):
        assert rreport[key] == report[key], key
    # the point left at the end is final: a third run trains nothing and returns the same model
    again, areport = train_reward(cfg, data, resume=point)
    assert areport["resumed_from_step"] == cfg.steps and areport["heldout_loss"] == report["heldout_loss"]


def test_a_resume_point_of_another_run_is_ignored_with_a_reason(tmp_path: Path) -> None:
    point = tmp_path / "resume.pt"
    cfg = small_mlp(steps=20, log_every=10)
    train_reward(cfg, synthetic(100), resume=point)
    _, other_cfg = train_reward(replace(cfg, lr=1e-3), synthetic(100), resume=point)
    assert other_cfg["resumed_from_step"] == 0 and "another config (lr)" in other_cfg["resume_note"]
    _, other_data = train_reward(replace(cfg, lr=1e-3), synthetic(100, seed=1), resume=point)
    assert other_data["resumed_from_step"] == 0 and "other queries" in other_data["resume_note"]
    point.write_bytes(b"not a torch file")
    _, broken = train_reward(cfg, synthetic(100), resume=point)
    assert broken["resumed_from_step"] == 0 and "unreadable" in broken["resume_note"]
    _, threads = train_reward(replace(cfg, num_threads=1), synthetic(100), resume=point)  # rewritten by the last run
    assert threads["resumed_from_step"] == 20  # the thread count may change between runs


def test_should_stop_ends_training_before_the_next_step_and_keeps_the_resume_point(tmp_path: Path) -> None:
    from adapters.learning.reward_training import TrainingStopped

    cfg = small_mlp(steps=60, log_every=10)
    asked: list[int] = []

    def stop() -> bool:
        asked.append(1)
        return len(asked) > 25  # after 25 steps
    point = tmp_path / "resume.pt"
    with pytest.raises(TrainingStopped, match="before step 26"):
        train_reward(cfg, synthetic(100), resume=point, resume_every=10, should_stop=stop)
    _, report = train_reward(cfg, synthetic(100), resume=point)
    assert report["resumed_from_step"] == 20


def test_a_resume_point_from_before_a_new_config_field_still_resumes(tmp_path: Path) -> None:
    from adapters.learning import reward_resume

    point = tmp_path / "resume.pt"
    cfg = small_mlp(steps=20, log_every=10)
    train_reward(cfg, synthetic(100), resume=point)
    blob = torch.load(point, weights_only=True)
    del blob["config"]["action_frame"]  # as written by a version without the field
    torch.save(blob, point)
    _, report = train_reward(cfg, synthetic(100), resume=point)
    assert report["resumed_from_step"] == 20 and report["resume_note"] == ""
    blob["config"]["no_such_field"] = 1
    torch.save(blob, point)
    assert reward_resume.load(point, cfg.to_dict(), "x", complete=lambda c: RewardTrainConfig.from_dict(c).to_dict())[1].startswith(
        f"resume point {point} has a config this version cannot read")


def test_patience_stops_once_validation_has_not_improved_for_that_many_log_steps() -> None:
    data = synthetic(200)
    cfg = small_mlp(steps=400, log_every=10, validation_fraction=0.25, selection="validation", lr=3e-2)  # a high rate: validation peaks early
    _, full = train_reward(cfg, data)
    _, short = train_reward(replace(cfg, patience=3), data)
    assert short["early_stopped"] and short["steps"] == short["selected_step"] + 30 < 400
    after = [h for h in short["history"] if h[0] > short["selected_step"]]
    assert len(after) == 3 and all((h[3], -h[4]) <= (short["validation_accuracy"], -short["validation_loss"]) for h in after)
    assert short["history"] == full["history"][:len(short["history"])]  # the same run, cut short
    with pytest.raises(ValueError, match="patience"):
        RewardTrainConfig(patience=3)  # no validation split to be patient about


def test_patience_can_be_added_when_resuming(tmp_path: Path) -> None:
    data = synthetic(200)
    cfg = small_mlp(steps=400, log_every=10, validation_fraction=0.25, selection="validation", lr=3e-2)
    point = tmp_path / "resume.pt"
    with pytest.raises(_Killed):
        train_reward(cfg, data, _kill_at(60), resume=point, resume_every=10)
    _, resumed = train_reward(replace(cfg, patience=3), data, resume=point)
    _, straight = train_reward(replace(cfg, patience=3), data)
    assert resumed["resumed_from_step"] == 60 and resumed["resume_note"] == ""
    # the kept state is the same; patience that was not there before the stop applies at the next log step
    assert straight["steps"] < 60 and resumed["early_stopped"] and resumed["steps"] == 70
    assert resumed["selected_step"] == straight["selected_step"] and resumed["heldout_loss"] == straight["heldout_loss"]


def _feature0_score(data: PreferenceQueries) -> Callable[[torch.nn.Module], float]:
    """A label-free score for the tests: how well the model's segment scores follow obs feature 0's mean."""
    from adapters.learning.reward_training import segment_scores, query_tensors

    b = query_tensors(data, torch.device("cpu"))
    target = torch.as_tensor(data.obs1[:, :, 0].mean(1) - data.obs0[:, :, 0].mean(1))

    def score(model: torch.nn.Module) -> float:
        was = model.training
        model.eval()
        with torch.inference_mode():
            s0, s1 = segment_scores(model.members[0], b)
        model.train(was)
        return float(((s1 - s0).sign() == target.sign()).float().mean())

    return score


def test_label_free_selection_keeps_the_best_scored_state_of_the_same_trajectory() -> None:
    data = synthetic(200)
    cfg = small_mlp(steps=300, log_every=10, validation_fraction=0.25, selection="validation", lr=3e-2)
    calls: list[int] = []
    inner = _feature0_score(data)

    def score(model: torch.nn.Module) -> float:
        calls.append(1)
        return inner(model)

    _, by_val = train_reward(cfg, data)
    model, by_auc = train_reward(replace(cfg, selection="auc"), data, label_free=score)
    _, last = train_reward(replace(cfg, selection="last"), data, label_free=inner)
    assert len(calls) == 30
    # scoring draws nothing from the training's random streams: the three runs train the same states
    assert [h[:5] for h in by_auc["history"]] == by_val["history"] == [h[:5] for h in last["history"]]
    scores = {int(h[0]): h[5] for h in by_auc["history"]}
    assert by_auc["selected_step"] == min(s for s, a in scores.items() if a == max(scores.values()))  # ties: the earlier
    assert by_auc["selected_auc"] == max(scores.values()) == inner(model)
    assert by_auc["selection"] == "auc" and by_val["selection"] == "validation"
    assert last["selected_step"] == 300 and last["selected_auc"] == scores[300]
    with pytest.raises(ValueError, match="label_free"):
        train_reward(replace(cfg, selection="auc"), data)


def test_label_free_patience_and_a_score_without_a_validation_split() -> None:
    data = synthetic(200)
    cfg = small_mlp(steps=400, log_every=10, lr=3e-2, selection="auc", patience=3)
    _, report = train_reward(cfg, data, label_free=_feature0_score(data))
    assert report["early_stopped"] and report["steps"] == report["selected_step"] + 30
    assert all(h[3] is None and h[4] is None for h in report["history"])  # no validation split: no validation scores
    assert report["validation_accuracy"] is None and report["selected_auc"] is not None
    with pytest.raises(ValueError, match="patience"):
        RewardTrainConfig(selection="last", patience=3)
    with pytest.raises(ValueError, match="selection"):
        RewardTrainConfig(selection="best")  # type: ignore[arg-type]
