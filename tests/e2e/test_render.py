"""``splc render``: a collected dataset drawn as a PNG, animated as a GIF, compared side by side."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from tests.conftest import REPO

pytestmark = pytest.mark.e2e


def splc(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "services.cli.main", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=600, env={**os.environ, "PYTHONPATH": str(REPO)})


@pytest.fixture(scope="module")
def collection(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("render")
    out = tmp / "c"
    done = splc("collect", "--transitions", "600", "--worlds", "4", "--out", str(out), "--no-progress", "--json", cwd=tmp)
    assert done.returncode == 0, done.stdout + done.stderr
    return out


def test_png_of_an_episode(collection: Path, tmp_path: Path) -> None:
    png = tmp_path / "ep0.png"
    done = splc("render", str(collection), "--episode", "0", "-o", str(png), "--json", cwd=tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
    info = json.loads(done.stdout.strip().splitlines()[-1])
    assert info["episode"] == 0 and info["steps"] > 0 and info["pedestrians"] == 6
    assert info["outcome"] in ("success", "collision", "timeout", "running")
    with Image.open(png) as im:
        assert im.format == "PNG"
        w, h = im.size
        im.verify()
    assert 600 <= w <= 3000 and 500 <= h <= 3000
    assert png.stat().st_size > 20_000  # a drawing, not a blank canvas
    with Image.open(png) as im:  # gold of the robot is there
        rgb = np.asarray(im.convert("RGB")).reshape(-1, 3).astype(int)
    gold = (rgb[:, 0] > 220) & (rgb[:, 1] > 180) & (rgb[:, 1] < 230) & (rgb[:, 2] < 60)
    assert gold.sum() > 500


def test_gif_of_an_episode(collection: Path, tmp_path: Path) -> None:
    gif = tmp_path / "ep0.gif"
    done = splc("render", str(collection / "dataset"), "--episode", "0", "-o", str(gif), "--fps", "8", "--json",
                cwd=tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
    info = json.loads(done.stdout.strip().splitlines()[-1])
    with Image.open(gif) as im:
        assert im.format == "GIF"
        assert im.n_frames == info["steps"] + 1 > 5
        w, h = im.size
        assert 300 <= w <= 2000 and 250 <= h <= 2000
        assert abs(im.info["duration"] - 125) <= 10  # ms per frame at 8 fps (GIF keeps centiseconds)


def test_bad_episode_and_bad_suffix_exit_2(collection: Path, tmp_path: Path) -> None:
    out = tmp_path / "x.png"
    done = splc("render", str(collection), "--episode", "9999", "-o", str(out), cwd=tmp_path)
    assert done.returncode == 2
    message = done.stdout + done.stderr
    assert "episode 9999" in message and "available: 0.." in message
    assert not out.exists()
    done = splc("render", str(collection), "--episode", "0", "-o", str(tmp_path / "x.jpg"), cwd=tmp_path)
    assert done.returncode == 2 and ".png or .gif" in done.stdout + done.stderr


def test_reconstructed_pedestrians_move_like_pedestrians(collection: Path) -> None:
    """Every episode's recovered paths are continuous: no step faster than v_pref (1 m/s) allows."""
    from adapters.dataset_store import load
    from services.report.figures import episode_track

    data = load(collection / "dataset")
    arrays = data.arrays
    for ep in np.unique(arrays["episode"]):
        track = episode_track(arrays, int(ep), data.dt)
        speed = np.linalg.norm(np.diff(track.peds, axis=0), axis=-1) / track.dt
        assert speed.max() < 1.0 + 1e-3, f"episode {ep}"
        np.testing.assert_allclose(track.robot[1:-1], arrays["robot_pos"][arrays["episode"] == ep][1:])


def test_comparison_of_panels(collection: Path, tmp_path: Path) -> None:
    from adapters.dataset_store import load
    from services.report.figures import load_track, render_comparison

    loaded = load(collection / "dataset")
    out = render_comparison([("from a directory", collection, 0), ("from a Dataset", loaded, 1),
                             ("from a track", load_track(collection, 2), 2)], tmp_path / "cmp.png", title="three")
    with Image.open(out) as im:
        w, h = im.size
    assert w > 2 * h > 0
    with pytest.raises(ValueError, match="episode 4242"):
        render_comparison([("missing", collection, 4242)], tmp_path / "none.png")
