"""``splc label`` end to end: labeller and recorder processes, preference dataset from the recording."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from adapters import preference_store
from tests.conftest import REPO

pytestmark = pytest.mark.e2e


def splc(*args: str, cwd: Path) -> str:
    out = subprocess.run([sys.executable, "-m", "services.cli.main", *args], capture_output=True, text=True, cwd=cwd,
                         timeout=600, env={**os.environ, "PYTHONPATH": str(REPO)})
    assert out.returncode == 0, out.stdout + out.stderr
    return out.stdout.strip().splitlines()[-1]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("labelds")
    splc("collect", "--transitions", "6000", "--worlds", "16", "--out", str(tmp / "c"), "--no-progress", "--json", cwd=tmp)
    return tmp / "c"


def test_splc_and_hpr_label_sets_are_recorded_completely(dataset: Path, tmp_path: Path) -> None:
    a = json.loads(splc("label", str(dataset), "--method", "splc", "--queries", "20", "--out", str(tmp_path / "s"), "--json", cwd=tmp_path))
    b = json.loads(splc("label", str(dataset), "--method", "hpr", "--queries", "20", "--out", str(tmp_path / "h"), "--json", cwd=tmp_path))
    assert a["queries_recorded"] == 20 and a["lost_messages"] == 0 and b["queries_recorded"] == 20
    sa, ma = preference_store.load(tmp_path / "s")
    sb, mb = preference_store.load(tmp_path / "h")
    assert sa["obs0"].shape == (20, 15, 78) and sa["act1"].shape == (20, 15, 2)
    assert np.array_equal(sa["start0"], sb["start0"]) and ma["dataset"] == mb["dataset"]
    assert np.allclose(sa["y"].sum(axis=1), 1.0)
    assert sum(v for k, v in ma["stats"].items() if k.startswith("branch/")) == 20


def test_human_labels_from_a_file(dataset: Path, tmp_path: Path) -> None:
    labels = tmp_path / "human.jsonl"
    labels.write_text("\n".join(json.dumps({"start0": 0, "start1": 200 + i, "label": i % 3 - 1}) for i in range(5)))
    info = json.loads(splc("label", str(dataset), "--method", "human", "--human-labels", str(labels), "--queries", "5",
                           "--out", str(tmp_path / "u"), "--json", cwd=tmp_path))
    arrays, _meta = preference_store.load(tmp_path / "u")
    assert info["queries_recorded"] == 5
    assert arrays["y"].tolist()[:3] == [[0.5, 0.5], [1.0, 0.0], [0.0, 1.0]]
