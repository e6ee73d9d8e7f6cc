"""The prepared GPU run (training/gpu/train_default.sh): its settings, and its whole code path
(train, checkpoint, export to F16, copy the log) run for two tiny steps on the CPU."""

import csv
import json
import os
import re
import subprocess
import sys

import numpy as np

from training.gpu.run import WEIGHTS_NAME, gpu_config

from .conftest import REPO, require_shared

SCRIPT = REPO / "training" / "gpu" / "train_default.sh"


def test_the_gpu_settings_are_amp_a_larger_batch_and_minute_checkpoints(tmp_path):
    require_shared("data/fisheye/synwoodscape/FV.json")
    cfg = gpu_config(tmp_path, 450, REPO / "weights" / "default.safetensors", smoke=False)
    assert cfg["amp"] is True and cfg["device"] == "auto"
    assert cfg["optim"]["batch_size"] >= 4 * 3, "larger than the CPU recipe's batch of 3"
    assert cfg["checkpoint_every_s"] == 60 and cfg["wall_budget_s"] == 450
    assert cfg["data"]["num_workers"] > 0, "the generator feeds the GPU from worker processes"
    variants = [e["args"]["variant"] for e in cfg["data"]["mixture"]]
    assert "fisheye" in variants and cfg["lowlight"]["enabled"] is True
    assert all(len(e["args"].get("cameras", [1] * 5)) == 5 for e in cfg["data"]["mixture"])
    # The hard stop (timeout plus its kill grace) leaves the export time within 9 minutes.
    text = SCRIPT.read_text()
    limit, grace = map(int, re.search(r"timeout -k (\d+) (\d+)", text).groups()[::-1])
    default_train = int(re.search(r"VKFLOW_GPU_TRAIN_S:-(\d+)", text).group(1))
    assert default_train < limit and limit + grace <= 540 - 20


def read_safetensors_header(path):
    raw = path.read_bytes()
    size = int.from_bytes(raw[:8], "little")
    return json.loads(raw[8 : 8 + size])


def test_the_gpu_command_runs_two_steps_on_the_cpu(tmp_path):
    require_shared("data/fisheye/synwoodscape/FV.json")
    out, work = tmp_path / "out", tmp_path / "work"
    env = {
        **os.environ,
        "OUT": str(out),
        "VKFLOW_GPU_WORK": str(work),
        "VKFLOW_GPU_SMOKE": "1",
        "PYTHON": sys.executable,
        "OMP_NUM_THREADS": "1",
    }
    result = subprocess.run(
        ["bash", str(SCRIPT)], env=env, capture_output=True, text=True, timeout=300
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "training exit status 0" in result.stdout
    header = read_safetensors_header(out / WEIGHTS_NAME)
    dtypes = {v["dtype"] for k, v in header.items() if k != "__metadata__"}
    assert dtypes == {"F16"}
    with open(out / "log.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["step"] for r in rows] == ["1", "2"]
    assert np.isfinite([float(r["loss"]) for r in rows]).all()
    assert json.loads((out / "summary.json").read_text())["step"] == 2
    # Only small files come back from a device machine; the checkpoints stay in the work dir.
    assert not list(out.glob("*.pt")) and (work / "checkpoint.pt").exists()
    assert all(p.stat().st_size < 4 * 2**20 for p in out.iterdir())
