"""The dataset store: ``load`` opens a Dataset (arrays, meta, root) that knows its time step and reward columns."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from adapters import dataset_store
from adapters.dataset_store import DatasetError
from splc_domain.crowd import get_profile
from contracts.errors import SplcError

pytestmark = pytest.mark.unit


def tiny(path: Path, **meta: object) -> Path:
    n = 6
    arrays = {"observations": np.zeros((n, 78), np.float32), "rewards": np.arange(n, dtype=np.float32),
              "episode": np.repeat([0, 1], 3).astype(np.int64), "step": np.tile(np.arange(3), 2).astype(np.int32)}
    return dataset_store.save(path, arrays, dict(meta))


def test_load_opens_a_dataset_with_its_size_id_world_and_dt(tmp_path: Path) -> None:
    data = dataset_store.load(tiny(tmp_path / "d", profile="paper", dt=0.5))
    assert data.root == tmp_path / "d" and data.transitions == 6 and data.world == "paper" and data.dt == 0.5
    assert data.id == data.meta["content_sha256"][:16] and len(data.id) == 16
    assert data.arrays["episode"].tolist() == [0, 0, 0, 1, 1, 1]


def test_a_dataset_without_dt_in_its_meta_takes_its_world_profiles(tmp_path: Path) -> None:
    root = tiny(tmp_path / "old", profile="paper", dt=0.5)
    meta = json.loads((root / "meta.json").read_text())
    del meta["dt"], meta["profile"]  # written before meta.json held either
    (root / "meta.json").write_text(json.dumps(meta))
    data = dataset_store.load(root)
    assert data.world == dataset_store.DEFAULT_WORLD and data.dt == get_profile(dataset_store.DEFAULT_WORLD).dt


def test_a_new_dataset_must_say_its_dt(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="needs its dt"):
        tiny(tmp_path / "d", profile="reference")


def test_reward_columns_by_name(tmp_path: Path) -> None:
    root = tiny(tmp_path / "d", dt=0.25)
    dataset_store.add_reward_column(root, "hr", np.full(6, 2.0), {"source": "test"})
    data = dataset_store.load(root)
    assert data.reward_column("env").tolist() == list(range(6)) and data.reward_column("hr").tolist() == [2.0] * 6
    with pytest.raises(DatasetError, match=r"no reward column 'splc' \(has: env, hr\)"):
        data.reward_column("splc")


def test_observation_views_by_name(tmp_path: Path) -> None:
    root = tiny(tmp_path / "d", dt=0.25)
    with pytest.raises(DatasetError, match=r"no observation view 'tracker' \(has: none; `splc perceive`"):
        dataset_store.load(root).observation_view("tracker")
    obs = np.ones((6, 78), np.float32)
    dataset_store.add_observation_view(root, "tracker", obs, 2 * obs, {"source": "test"})
    data = dataset_store.load(root)
    view = data.observation_view("tracker")
    assert view["observations"].tolist() == obs.tolist() and view["next_observations"].tolist() == (2 * obs).tolist()
    assert data.meta["observation_views"] == {"tracker": {"source": "test"}}
    with pytest.raises(DatasetError, match="shape"):
        dataset_store.add_observation_view(root, "short", obs[:5], obs[:5], {})
    with pytest.raises(DatasetError, match="NaN"):
        dataset_store.add_observation_view(root, "bad", np.full((6, 78), np.nan), obs, {})


def test_a_linked_copys_new_columns_leave_the_source_as_it_was(tmp_path: Path) -> None:
    src = tiny(tmp_path / "src", dt=0.25)
    dataset_store.add_reward_column(src, "hr", np.full(6, 1.0), {})
    (src / "run" / "logs").mkdir(parents=True)  # a job's run directory inside: not part of the dataset
    dst = dataset_store.linked_copy(src, tmp_path / "dst")
    assert not (dst / "run").exists()
    dataset_store.add_reward_column(dst, "hr", np.full(6, 5.0), {})  # the same column again, in the copy
    assert dataset_store.load(src).reward_column("hr").tolist() == [1.0] * 6  # not written through the hard link
    assert dataset_store.load(dst).reward_column("hr").tolist() == [5.0] * 6


def test_a_second_relabelling_into_one_directory_keeps_the_first_ones_column(tmp_path: Path) -> None:
    src = tiny(tmp_path / "src", dt=0.25)
    dst = dataset_store.linked_copy(src, tmp_path / "dst")
    dataset_store.add_reward_column(dst, "hr", np.full(6, 1.0), {"source": "hr"})
    dataset_store.add_observation_view(dst, "tracker", np.ones((6, 78)), np.ones((6, 78)), {"source": "tracker"})
    dataset_store.linked_copy(src, dst)  # the next relabelling starts from the source again
    dataset_store.add_reward_column(dst, "splc", np.full(6, 2.0), {"source": "splc"})
    data = dataset_store.load(dst)
    assert data.meta["reward_columns"] == {"hr": {"source": "hr"}, "splc": {"source": "splc"}}
    assert data.meta["observation_views"] == {"tracker": {"source": "tracker"}}
    assert dataset_store.reward_columns(dst) == ["env", "hr", "splc"] and data.reward_column("hr").tolist() == [1.0] * 6


def test_reward_columns_are_read_from_the_files(tmp_path: Path) -> None:
    root = tiny(tmp_path / "d", dt=0.25)
    np.save(root / "reward_w-auc.npy", np.zeros(6, np.float32))  # a column meta.json does not list
    assert dataset_store.reward_columns(root) == ["env", "w-auc"]
    with pytest.raises(DatasetError, match=r"no reward column 'splc' \(has: env, w-auc\)"):
        dataset_store.load(root).reward_column("splc")


def test_a_linked_copy_over_another_dataset_is_refused_and_leaves_it(tmp_path: Path) -> None:
    src = tiny(tmp_path / "src", dt=0.25)
    other = tmp_path / "other"
    dataset_store.save(other, {"rewards": np.ones(3, np.float32)}, {"dt": 0.25})
    before = (other / "meta.json").read_text()
    with pytest.raises(DatasetError, match=r"holds another dataset .*choose another output directory"):
        dataset_store.linked_copy(src, other)
    assert (other / "meta.json").read_text() == before and dataset_store.load(other).transitions == 3


def test_a_directory_that_is_not_a_dataset_is_a_dataset_error(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="is not a dataset") as caught:
        dataset_store.load(tmp_path)
    assert isinstance(caught.value, SplcError) and isinstance(caught.value, ValueError)
