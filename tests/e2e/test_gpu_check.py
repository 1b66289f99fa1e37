"""``deploy/gpu_check.sh``: one line and exit 2 where torch sees no GPU; the figures it prints otherwise."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from services.bench import device_check

pytestmark = pytest.mark.e2e
ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has a GPU: the script would run, not refuse")
def test_without_a_gpu_the_script_says_so_in_one_line_and_exits_2() -> None:
    r = subprocess.run([str(ROOT / "deploy" / "gpu_check.sh")], capture_output=True, text=True, timeout=120,
                       env={**os.environ, "PYTHON": sys.executable})
    assert r.returncode == 2, r.stderr
    assert r.stdout == "" and len(r.stderr.strip().splitlines()) == 1 and "CUDA" in r.stderr


def test_the_check_times_the_paper_cells_on_the_device_it_is_given() -> None:
    r = device_check.rl_rate("iql", "cpu", steps=2)
    assert r["steps"] == 2 and r["steps_per_s"] > 0 and r["encoder"] == "deepsets" and r["batch"] == 256
    if not torch.cuda.is_available():
        with pytest.raises(RuntimeError, match="no CUDA"):
            device_check.run("cuda", rl_steps=1, pt_steps=1)
