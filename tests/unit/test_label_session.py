"""The labelling page's session on disk: same pairs as the labeller, a kill loses nothing, outputs, agreement."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from adapters import dataset_store, preference_store
from services.label_ui.agreement import session_agreement
from services.label_ui.session import LabelSession, SessionError, SessionSettings
from services.labeller.service import human_queries, read_human_labels
from splc_domain.preferences.labelling import LabelRequest, sample_pairs

pytestmark = pytest.mark.unit

EPISODES, STEPS, PEDS = 40, 20, 2


def synthetic_dataset(path: Path, seed: int = 0) -> Path:
    rng = np.random.default_rng(seed)
    n = EPISODES * STEPS
    episode = np.repeat(np.arange(EPISODES), STEPS)
    step = np.tile(np.arange(STEPS), EPISODES).astype(np.int32)
    obs = rng.normal(size=(n, 13 * PEDS)).astype(np.float32)
    obs[:, 3], obs[:, 10], obs[:, 13 + 10] = 0.3, 0.3, 0.3           # robot radius, two present pedestrians
    pos = np.stack([np.zeros(n), -4 + 0.2 * step], axis=1).astype(np.float32)
    outcome = np.zeros(n, dtype=np.int8)
    last = step == STEPS - 1
    outcome[last] = np.where(np.arange(EPISODES) % 3 == 0, 2, 1)      # every third episode ends in a collision
    arrays = {"observations": obs, "next_observations": obs, "actions": rng.normal(size=(n, 2)).astype(np.float32),
              "episode": episode, "step": step, "robot_pos": pos, "next_robot_pos": pos + np.float32(0.2) * np.array([0, 1], np.float32),
              "robot_goal": np.tile(np.array([[0.0, 4.0]], np.float32), (n, 1)), "outcome": outcome,
              "danger": rng.random(n) < 0.1, "dmin": rng.random(n).astype(np.float32), "goal_dist": (8 - 0.2 * step).astype(np.float32),
              "rewards": np.zeros(n, np.float32), "terminals": last, "timeouts": np.zeros(n, bool)}
    return dataset_store.save(path, arrays, {"dt": 0.25, "profile": "reference"})


@pytest.fixture
def dataset(tmp_path: Path) -> Path:
    return synthetic_dataset(tmp_path / "ds")


def test_the_pairs_are_the_labellers_and_answers_become_both_outputs(dataset: Path, tmp_path: Path) -> None:
    s = LabelSession(dataset, tmp_path / "s", SessionSettings(queries=6, per_pair=1))
    try:
        data = dataset_store.load(dataset)
        pairs = sample_pairs(data.arrays, LabelRequest("splc", 6))
        assert s.next_for("ann")["pair"] == 0 and s.next_for("bob")["pair"] == 1
        s.answer({"kind": "label", "annotator": "ann", "pair": 0, "choice": "right"})
        s.answer({"kind": "label", "annotator": "bob", "pair": 1, "choice": "equal"})
        scene = s.scene(1)
        assert len(scene["left"]["robot"]) == 16 and len(scene["left"]["peds"][0]) == PEDS
        with pytest.raises(ValueError):
            s.answer({"kind": "label", "annotator": "ann", "pair": 0, "choice": "left"})
    finally:
        s.close()
    rows = [json.loads(line) for line in (tmp_path / "s" / "human_labels.jsonl").read_text().splitlines()]
    assert [(r["pair"], r["annotator"], r["label"]) for r in rows] == [(0, "ann", 1), (1, "bob", -1)]
    assert [(r["start0"], r["start1"]) for r in rows] == [(int(pairs.start0[i]), int(pairs.start1[i])) for i in (0, 1)]
    arrays, meta = preference_store.load(tmp_path / "s")
    assert arrays["y"].tolist() == [[0.0, 1.0], [0.5, 0.5]] and meta["dataset"] == data.id
    # the labeller reads the page's file (by its directory) into the same pairs and labels
    lq = human_queries(data.arrays, read_human_labels(tmp_path / "s", data.id, data.transitions, 15), 15)
    assert lq.pairs.start1.tolist() == [r["start1"] for r in rows] and lq.y.tolist() == arrays["y"].tolist()


def test_a_write_cut_by_a_kill_is_dropped_and_the_rest_replayed(dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "s"
    s = LabelSession(dataset, out, SessionSettings(queries=6))
    s.answer({"kind": "label", "annotator": "ann", "pair": 0, "choice": "left"})
    s._log.close()  # as a SIGKILL would leave it: no close(), and half a line written after the last answer
    with open(out / "events.jsonl", "a") as f:
        f.write('{"kind": "label", "annotator": "ann", "pa')
    again = LabelSession(dataset, out, SessionSettings(queries=6))
    try:
        assert again.summary()["progress"]["labels"] == 1
        again.answer({"kind": "label", "annotator": "ann", "pair": 1, "choice": "left"})
    finally:
        again.close()
    lines = (out / "events.jsonl").read_text().splitlines()
    assert len(lines) == 2 and all(json.loads(line)["pair"] in (0, 1) for line in lines)


def test_a_session_of_another_dataset_or_other_settings_is_refused(dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "s"
    LabelSession(dataset, out, SessionSettings(queries=6)).close()
    other = synthetic_dataset(tmp_path / "other", seed=1)
    with pytest.raises(SessionError, match="holds labels of dataset"):
        LabelSession(other, out, SessionSettings(queries=6))
    with pytest.raises(SessionError, match="queries 6 \\(asked 7\\)"):
        LabelSession(dataset, out, SessionSettings(queries=7))
    with pytest.raises(SessionError, match="not a dataset"):
        LabelSession(tmp_path / "nothing", tmp_path / "t", SessionSettings())


def test_agreement_kappa_between_annotators_and_with_splc(dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "s"
    s = LabelSession(dataset, out, SessionSettings(queries=8, per_pair=2))
    splc = json.loads((out / "session.json").read_text())["splc_label"]
    choice = {0: "left", 1: "right", -1: "equal"}
    try:
        for p in range(8):
            s.answer({"kind": "label", "annotator": "ann", "pair": p, "choice": choice[splc[p]]})  # always agrees with SPLC
            s.answer({"kind": "label", "annotator": "bob", "pair": p, "choice": choice[splc[p]] if p < 4 else "equal"})
    finally:
        s.close()
    a = session_agreement(out)
    from sklearn.metrics import cohen_kappa_score

    bob = [splc[p] if p < 4 else -1 for p in range(8)]
    expected = cohen_kappa_score(splc, bob, labels=[-1, 0, 1]) if len(set(splc) | set(bob)) > 1 else None
    between = a["between_annotators"]["pairs_of_annotators"][0]
    assert between["n"] == 8 and between["annotators"] == ["ann", "bob"]
    assert between["kappa"] == pytest.approx(expected) if expected is not None else between["kappa"] is None
    assert a["people_vs_splc"]["by_annotator"]["ann"]["agreement"] == 1.0
    assert sum(v["n"] for v in a["people_vs_splc"]["by_criterion"].values()) == 16
