"""``splc label-ui`` end to end: a real server process, two annotators in real headless Chromium browsers.

The browsers are Debian's chromium driven through its chromedriver by Selenium
(``deploy/install_browser.sh``). Two annotators label 10 pairs each by keyboard, one reloads
the page midway; the server is then killed (SIGKILL) and restarted, and nothing is lost. The
labels then train a reward model (``splc reward train --method hpr``) and give kappa
(``splc label agreement``). The page's screenshot is kept in the test's directory (and in
``$SPLC_SCREENSHOT_DIR`` when that is set).
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from adapters import dataset_store, preference_store
from tests.conftest import REPO

pytestmark = pytest.mark.e2e

QUERIES = 24
ENV = {**os.environ, "PYTHONPATH": str(REPO)}


def splc(*args: str, cwd: Path, check: bool = True, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    out = subprocess.run([sys.executable, "-m", "services.cli.main", *args], capture_output=True, text=True, cwd=cwd,
                         timeout=timeout, env=ENV)
    if check:
        assert out.returncode == 0, out.stdout + out.stderr
    return out


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("labeluids")
    splc("collect", "--transitions", "6000", "--worlds", "16", "--out", str(tmp / "c"), "--no-progress", "--json", cwd=tmp)
    return tmp / "c" / "dataset"


class Server:
    """A ``splc label-ui`` process on a free loopback port; ``url`` is what it printed."""

    def __init__(self, dataset: Path, out: Path, *extra: str, queries: int = QUERIES) -> None:
        self.proc = subprocess.Popen([sys.executable, "-m", "services.cli.main", "label-ui", str(dataset), "--queries", str(queries),
                                      "--out", str(out), "--port", "0", *extra], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, env=ENV, cwd=out.parent)
        line = self.proc.stdout.readline()  # type: ignore[union-attr]
        assert line.startswith("labelling page: http://127.0.0.1:"), line + self.proc.stdout.read()  # type: ignore[union-attr]
        self.url = line.split()[2]

    def kill(self) -> None:
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(timeout=10)

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(timeout=20)


def api(url: str, path: str) -> dict:
    import urllib.request

    with urllib.request.urlopen(url.rstrip("/") + path, timeout=10) as r:
        return json.loads(r.read())


def browser():  # type: ignore[no-untyped-def]
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    chromium, driver = shutil.which("chromium"), shutil.which("chromedriver")
    assert chromium and driver, "Debian's chromium and chromium-driver are needed: run deploy/install_browser.sh"
    opts = webdriver.ChromeOptions()
    opts.binary_location = chromium
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1300,1000"):
        opts.add_argument(arg)
    return webdriver.Chrome(service=Service(executable_path=driver), options=opts)


@pytest.fixture
def browsers() -> Iterator[list]:
    made: list = []
    yield made
    for b in made:
        b.quit()


def mine(b) -> int:  # type: ignore[no-untyped-def]
    text = b.find_element("id", "progress-text").text
    return int(text.split("yours: ")[1].split(" ")[0]) if "yours: " in text else -1


def press(b, key: str, expect_mine: int) -> None:  # type: ignore[no-untyped-def]
    """Types ``key`` on the page (not in a field) and waits until the annotator's count is ``expect_mine``."""
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.support.ui import WebDriverWait

    WebDriverWait(b, 20).until(lambda d: d.execute_script("return !state.busy && state.pair !== null"))
    ActionChains(b).send_keys(key).perform()
    WebDriverWait(b, 20).until(lambda d: mine(d) == expect_mine and d.execute_script("return !state.busy"),
                               f"count {expect_mine} after {key!r}: {b.find_element('id', 'status').text}")


def sign_in(b, url: str, name: str) -> None:  # type: ignore[no-untyped-def]
    from selenium.webdriver.common.keys import Keys
    from selenium.webdriver.support.ui import WebDriverWait

    b.get(url)
    field = b.find_element("id", "annotator")
    field.clear()
    field.send_keys(name + Keys.ENTER)
    WebDriverWait(b, 20).until(lambda d: mine(d) == 0)


def test_two_annotators_label_by_keyboard_and_a_killed_server_loses_nothing(dataset: Path, tmp_path: Path,
                                                                               browsers: list) -> None:
    from selenium.webdriver.common.keys import Keys
    from selenium.webdriver.support.ui import WebDriverWait

    out = tmp_path / "session"
    server = Server(dataset, out, "--per-pair", "2")
    try:
        ann, bob = browser(), browser()
        browsers += [ann, bob]
        sign_in(ann, server.url, "ann")
        sign_in(bob, server.url, "bob")
        left, right, equal = Keys.ARROW_LEFT, Keys.ARROW_RIGHT, Keys.ARROW_DOWN
        ann_keys = [left, right, "1", "2", equal, left, "=", right, left, left]
        bob_keys = [right, right, left, "2", "1", equal, right, left, right, left]
        for i in range(5):  # at once: their answers interleave
            press(ann, ann_keys[i], i + 1)
            press(bob, bob_keys[i], i + 1)
        press(bob, "u", 4)        # bob takes back his 5th label: that pair is on his screen again
        press(bob, bob_keys[4], 5)
        ann.refresh()             # ann reloads midway: the name is remembered and she carries on
        WebDriverWait(ann, 20).until(lambda d: mine(d) == 5)
        assert ann.find_element("id", "annotator").get_attribute("value") == "ann"
        for i in range(5, 10):
            press(ann, ann_keys[i], i + 1)
            press(bob, bob_keys[i], i + 1)
        screenshots = [tmp_path / "label-ui.png"]
        if os.environ.get("SPLC_SCREENSHOT_DIR"):
            screenshots.append(Path(os.environ["SPLC_SCREENSHOT_DIR"]) / "label-ui.png")
        ann.execute_script("state.playing = false; state.t = 9; draw();")
        for shot in screenshots:
            shot.parent.mkdir(parents=True, exist_ok=True)
            assert ann.save_screenshot(str(shot)) and shot.stat().st_size > 10_000
        # the two canvases were drawn on (not blank), and the keys are shown
        for side in ("left", "right"):
            assert ann.execute_script(f"""const c = document.getElementById('{side}'); const d = c.getContext('2d')
                .getImageData(0, 0, c.width, c.height).data; let n = 0; for (let i = 3; i < d.length; i += 4) if (d[i]) n++;
                return n;""") > 5000
        assert "left is better" in ann.find_element("id", "keys").text

        rows = [json.loads(line) for line in (out / "human_labels.jsonl").read_text().splitlines()]
        assert len(rows) == 20
        assert sorted((r["annotator"], r["pair"]) for r in rows) == sorted([("ann", p) for p in range(10)] + [("bob", p) for p in range(10)])
        from splc_domain.preferences.labelling import LabelRequest, sample_pairs

        data = dataset_store.load(dataset)
        pairs = sample_pairs(data.arrays, LabelRequest("splc", QUERIES))  # the labeller's sampler, the labeller's seed
        for r in rows:
            assert (r["start0"], r["start1"]) == (int(pairs.start0[r["pair"]]), int(pairs.start1[r["pair"]]))
            assert r["dataset"] == data.id
        code = {left: 0, "1": 0, right: 1, "2": 1, equal: -1, "=": -1}
        assert [r["label"] for r in rows if r["annotator"] == "ann"] == [code[k] for k in ann_keys]
        assert [r["label"] for r in rows if r["annotator"] == "bob"] == [code[k] for k in bob_keys]

        ann.get(server.url.rstrip("/") + "/agreement")  # the agreement page: its tables filled from /api/agreement
        WebDriverWait(ann, 20).until(lambda d: "ann & bob" in d.find_element("id", "between").text)
        assert "criterion" in ann.find_element("id", "splc").text
        ann.get(server.url)
        WebDriverWait(ann, 20).until(lambda d: mine(d) == 10)
        server.kill()
        before = (out / "human_labels.jsonl").read_text()
        port = server.url.rstrip("/").rsplit(":", 1)[1]
        server = Server(dataset, out, "--per-pair", "2", "--port", port)  # the same page address as before
        assert api(server.url, "/api/session")["progress"]["labels"] == 20
        assert (out / "human_labels.jsonl").read_text() == before
        ann.refresh()
        WebDriverWait(ann, 20).until(lambda d: mine(d) == 10)
        press(ann, left, 11)      # and labelling goes on where it stopped: the next pair is the 11th
        assert json.loads((out / "human_labels.jsonl").read_text().splitlines()[-1])["pair"] == 10
    finally:
        server.stop()
    arrays, meta = preference_store.load(out)  # written on the way out
    assert arrays["y"].shape == (21, 2) and meta["method"] == "human" and meta["dataset"] == data.id
    np.testing.assert_array_equal(arrays["obs0"][0], np.asarray(data.arrays["observations"][rows[0]["start0"]:rows[0]["start0"] + 15]))

    trained = splc("reward", "train", "--method", "hpr", "--labels", str(out), "--steps", "30", "--batch-size", "8",
                   "--heldout-fraction", "0.2", "--out", str(tmp_path / "reward"), "--json", cwd=tmp_path)
    metrics = json.loads(trained.stdout.strip().splitlines()[-1])["metrics"]
    assert 0.0 <= metrics["heldout_accuracy"] <= 1.0
    agreement = json.loads(splc("label", "agreement", str(out), "--json", cwd=tmp_path).stdout)
    pair = agreement["between_annotators"]["pairs_of_annotators"][0]
    assert pair["annotators"] == ["ann", "bob"] and pair["n"] == 10 and pair["kappa"] is not None
    assert agreement["people_vs_splc"]["all"]["n"] == 21
    text = splc("label", "agreement", str(out), cwd=tmp_path).stdout
    assert "kappa" in text


def test_bad_input_is_one_line_and_exit_2(dataset: Path, tmp_path: Path) -> None:
    missing = splc("label-ui", str(tmp_path / "nothing"), "--out", str(tmp_path / "s"), "--port", "0", cwd=tmp_path, check=False)
    assert missing.returncode == 2 and len(missing.stderr.strip().splitlines()) == 1 and "not a dataset" in missing.stderr
    assert not (tmp_path / "s").exists()

    busy = socket.socket()
    busy.bind(("127.0.0.1", 0))
    busy.listen(1)
    try:
        taken = splc("label-ui", str(dataset), "--out", str(tmp_path / "s"), "--port", str(busy.getsockname()[1]), cwd=tmp_path,
                     check=False, timeout=60)
    finally:
        busy.close()
    assert taken.returncode == 2 and len(taken.stderr.strip().splitlines()) == 1 and "cannot listen" in taken.stderr

    # a session of another dataset (the first 3000 transitions: other content, another id)
    data = dataset_store.load(dataset)
    other = tmp_path / "other"
    dataset_store.save(other, {k: np.asarray(v[:3000]) for k, v in data.arrays.items()}, {"dt": data.dt, "profile": data.world})
    session = tmp_path / "session"
    server = Server(other, session, queries=5)
    server.stop()
    events = (session / "events.jsonl").read_bytes()
    refused = splc("label-ui", str(dataset), "--queries", str(QUERIES), "--out", str(session), "--port", "0", cwd=tmp_path,
                   check=False, timeout=60)
    assert refused.returncode == 2 and len(refused.stderr.strip().splitlines()) == 1, refused.stderr
    assert "holds labels of dataset" in refused.stderr and (session / "events.jsonl").read_bytes() == events

    labels = tmp_path / "theirs.jsonl"
    labels.write_text(json.dumps({"pair": 0, "start0": 0, "start1": 40, "label": 0, "dataset": "0123456789abcdef"}) + "\n")
    res = splc("label", str(dataset), "--method", "human", "--human-labels", str(labels), "--out", str(tmp_path / "h"),
               cwd=tmp_path, check=False, timeout=60)
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1, res.stdout + res.stderr
    assert "holds labels of dataset 0123456789abcdef" in res.stderr and not (tmp_path / "h").exists()
