import csv
import json
import math
import os
import socket
import subprocess
import sys

import numpy as np
import torch

from training import losses
from training.config import load_config
from training.models import load_trusted
from training.train import build_dataset, build_optimizer, train

from .conftest import REPO

TINY = {
    "threads": 1,
    "model": {"arch": "training.tests.tiny:tiny_flow_net"},
    "data": {
        "mixture": [
            {
                "dataset": "generated",
                "args": {"count": 8, "size": [48, 48], "max_shift": 2, "blur_sigma": 2.0},
            }
        ],
        "crop": [40, 40],
        "augment": {
            "eraser_prob": 0.0,
            "photometric": False,
            "resize_prob": 0.0,
            "stretch_prob": 0.0,
        },
        "num_workers": 0,
    },
    "optim": {"lr": 2e-3, "batch_size": 4, "steps": 300, "weight_decay": 0.0},
    "loss": {"iters": 3},
    "validation": {"every": 0, "sets": []},
    "log_every": 1,
    "checkpoint_every": 1000,
}


def tiny_config(tmp_path, name, *overrides):
    cfg_path = tmp_path / f"{name}.json"
    cfg_path.write_text(json.dumps({**TINY, "name": name, "output": str(tmp_path / name)}))
    return load_config(str(cfg_path), list(overrides))


def read_log(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def test_a_few_hundred_steps_lower_the_training_loss(tmp_path):
    held_out = {
        "name": "gen",
        "dataset": "generated",
        "args": {"count": 4, "size": [48, 48], "max_shift": 2, "content_seed": 7},
        "iters": 3,
    }
    cfg = tiny_config(
        tmp_path, "fit", "validation.every=150", f"validation.sets={json.dumps([held_out])}"
    )
    train(cfg)
    rows = read_log(tmp_path / "fit" / "log.csv")
    losses = [float(r["loss"]) for r in rows]
    assert len(losses) == 300
    first, last = np.mean(losses[:20]), np.mean(losses[-20:])
    # Measured 3.6× with this seed; 2.5× leaves room for platform differences while a
    # broken optimiser, loss or data path (≈1×) fails clearly.
    assert first / last > 2.5, (first, last)
    val = {int(r["step"]): float(r["val_gen_epe"]) for r in rows if r["val_gen_epe"]}
    assert sorted(val) == [150, 300]
    # The bound comes from the same held-out pairs: zero flow scores ≈ 2.18 px there, and a
    # net that learnt nothing scores about that. Measured with this config: 0.38× zero flow
    # (seed 0, the test's); seeds 1 and 2 reach 0.35× and 0.65×, so 0.75× still separates a
    # trained net from an untrained one without depending on one lucky seed.
    zero = zero_flow_epe(held_out, cfg["seed"])
    assert val[300] < 0.75 * zero, (val[300], zero)


def zero_flow_epe(entry, seed):
    """The held-out EPE of a net that predicts no motion, computed like training.train.validate."""
    ds = build_dataset(entry, None, None, seed)
    epes = []
    for i in range(len(ds)):
        gt, valid = ds[i]["flow"][None], ds[i]["valid"][None]
        epes.append(losses.flow_metrics(torch.zeros_like(gt), gt, valid)["epe"])
    return float(np.nanmean(epes))


def test_one_cycle_schedule_shapes_the_parameter_updates(tmp_path):
    # One parameter with a constant gradient: AdamW's bias-corrected step is then lr·g/(|g|+ε)
    # = lr (no weight decay), so each step's update is the learning rate that step used.
    cfg = tiny_config(tmp_path, "schedule", "optim.steps=100", "optim.weight_decay=0")
    param = torch.nn.Parameter(torch.zeros(()))
    optimizer, scheduler = build_optimizer(cfg, torch.nn.ParameterList([param]))
    updates = []
    for _ in range(cfg["optim"]["steps"]):
        before = float(param)
        optimizer.zero_grad()
        param.grad = torch.ones(())
        optimizer.step()
        scheduler.step()
        updates.append(before - float(param))
    updates = np.array(updates)
    max_lr = cfg["optim"]["lr"]
    peak = int(np.argmax(updates))
    # Warm-up from max_lr/25 (OneCycleLR's start) to max_lr within the first 5 % of the
    # steps + 100, then a linear decay that has not reached zero at the last step.
    assert abs(updates[0] - max_lr / 25) < 0.02 * max_lr / 25, updates[:3]
    assert abs(updates[peak] - max_lr) < 1e-3 * max_lr, updates[peak]
    assert 0 < peak <= 0.05 * (cfg["optim"]["steps"] + 100), peak
    assert np.all(np.diff(updates[: peak + 1]) > 0), "the warm-up rises every step"
    decay = updates[peak:]
    assert np.all(np.diff(decay) < 0), "the decay falls every step"
    assert np.allclose(np.diff(decay, 2), 0, atol=1e-3 * max_lr), "the decay is linear"
    assert 0.3 * max_lr < updates[-1] < 0.7 * max_lr, updates[-1]


class GradientNormRecordingAdamW(torch.optim.AdamW):
    """AdamW that notes the gradient norm and learning rate it is given at each step (module
    level: the trainer's checkpoints pickle the scheduler, which refers to its optimiser)."""

    norms: list = []
    lrs: list = []

    def step(self, closure=None):
        grads = [
            p.grad.detach().flatten()
            for group in self.param_groups
            for p in group["params"]
            if p.grad is not None
        ]
        GradientNormRecordingAdamW.norms.append(float(torch.cat(grads).norm()))
        GradientNormRecordingAdamW.lrs.append(self.param_groups[0]["lr"])
        return super().step(closure)


def gradient_norms_seen_by_the_optimiser(tmp_path, monkeypatch, clip):
    """Trains 3 tiny steps with optim.clip=`clip`; the gradient norm at each optimiser step."""
    GradientNormRecordingAdamW.norms, GradientNormRecordingAdamW.lrs = [], []
    monkeypatch.setattr(torch.optim, "AdamW", GradientNormRecordingAdamW)
    train(tiny_config(tmp_path, f"clip{clip}", "optim.steps=3", f"optim.clip={clip}"))
    assert len(GradientNormRecordingAdamW.norms) == 3
    return GradientNormRecordingAdamW.norms


def test_the_trainer_clips_gradients_and_steps_the_schedule(tmp_path, monkeypatch):
    unclipped = gradient_norms_seen_by_the_optimiser(tmp_path, monkeypatch, 1e9)
    limit = 0.01
    # The tiny net's gradients are far above the limit, so clipping has something to do.
    assert min(unclipped) > 10 * limit, unclipped
    clipped = gradient_norms_seen_by_the_optimiser(tmp_path, monkeypatch, limit)
    assert max(clipped) <= limit * (1 + 1e-4), clipped
    assert min(clipped) >= limit * (1 - 1e-4), "clipping scales to the limit, not below it"
    # The trainer steps the schedule: the warm-up's rising learning rate reaches the optimiser.
    lrs = GradientNormRecordingAdamW.lrs
    assert math.isclose(lrs[0], TINY["optim"]["lr"] / 25, rel_tol=1e-6) and lrs[0] < lrs[1] < lrs[2]


def test_resume_gives_the_parameters_of_an_uninterrupted_run(tmp_path):
    overrides = ["optim.steps=12", "lowlight.enabled=true", "checkpoint_every=4"]
    whole = tiny_config(tmp_path, "whole", *overrides)
    train(whole)
    parts = tiny_config(tmp_path, "parts", *overrides, "stop_after=6")
    train(parts)
    assert not (tmp_path / "parts" / "final.pt").exists()
    assert load_trusted(tmp_path / "parts" / "checkpoint.pt")["step"] == 6
    resumed = tiny_config(tmp_path, "parts", *overrides)
    train(resumed, resume=True)
    a = load_trusted(tmp_path / "whole" / "final.pt")["model"]
    b = load_trusted(tmp_path / "parts" / "final.pt")["model"]
    assert a.keys() == b.keys()
    for name in a:
        # Same ops in the same order on one thread: bit-identical, not just close.
        assert torch.equal(a[name], b[name]), name
    log_whole = read_log(tmp_path / "whole" / "log.csv")
    log_parts = read_log(tmp_path / "parts" / "log.csv")
    assert [r["step"] for r in log_parts] == [str(s) for s in range(1, 13)]
    assert [r["loss"] for r in log_parts] == [r["loss"] for r in log_whole]
    assert float(log_whole[0]["loss_b"]) > 0, "the low-light pass must contribute L_b"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_cpu_processes_hold_identical_parameters(tmp_path):
    cfg_path = tmp_path / "ddp.json"
    cfg_path.write_text(
        json.dumps(
            {
                **TINY,
                "name": "ddp",
                "output": str(tmp_path / "ddp"),
                "optim": {**TINY["optim"], "steps": 5, "batch_size": 2},
                "save_rank_params": True,
            }
        )
    )
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO)}
    # torch 1.13's launcher cannot parse its own default "--redirects 0" under Python 3.11
    # (zero-valued IntFlag members are no longer iterated); an explicit non-zero value works
    # on every version.
    cmd = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--nproc_per_node=2",
        f"--master_port={free_port()}",
        "--redirects=2",
        "--tee=2",
        "-m",
        "training.train",
        "--config",
        str(cfg_path),
        "--set",
        "device=cpu",
    ]
    result = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=180)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-4000:]
    rank0 = load_trusted(tmp_path / "ddp" / "params_rank0.pt")
    rank1 = load_trusted(tmp_path / "ddp" / "params_rank1.pt")
    saved = load_trusted(tmp_path / "ddp" / "final.pt")["model"]
    for name in rank0:
        assert torch.equal(rank0[name], rank1[name]), name
        assert torch.equal(rank0[name], saved[name])
    start = __import__("training.tests.tiny", fromlist=["x"]).tiny_flow_net().state_dict()
    assert any(not torch.equal(start[n], rank0[n]) for n in start), "the ranks must have trained"


def test_raft_small_trains_through_the_framework(tmp_path):
    cfg = tiny_config(
        tmp_path,
        "raft",
        'model={"arch": "raft_small"}',
        "data.crop=[128, 128]",
        'data.mixture=[{"dataset": "generated", "args": {"count": 2, "size": [144, 144]}}]',
        "optim.steps=2",
        "optim.batch_size=1",
        "loss.iters=2",
        "lowlight.enabled=true",
    )
    info = train(cfg)
    assert np.isfinite(info["loss"]) and info["loss_b"] >= 0
    assert (tmp_path / "raft" / "final.pt").exists()


def test_schedules_reproduce_table_1():
    # Table 1 of the paper (docs/ARCHITECTURE.md §6): lr, batch, weight decay, crop, γ, mixture.
    table = {
        "chairs": (4e-4, 6, 1e-4, [368, 496], 0.8, {"chairs": 1.0}),
        "things": (1.2e-4, 3, 1e-4, [400, 720], 0.8, {"things": 1.0}),
        "sintel": (
            1.2e-4,
            3,
            1e-5,
            [368, 768],
            0.85,
            {"sintel": 0.67, "things": 0.12, "kitti": 0.13, "hd1k": 0.08},
        ),
        "finetune_w": (1e-4, 3, 1e-5, [600, 800], 0.85, {"synwoodscape": 1.0}),
        "joint_w": (
            1e-4,
            3,
            1e-5,
            [368, 768],
            0.85,
            {"synwoodscape": 0.65, "sintel": 0.17, "things": 0.13, "kitti": 0.03, "hd1k": 0.02},
        ),
    }
    for name, (lr, batch, wd, crop, gamma, mixture) in table.items():
        cfg = load_config(name)
        assert (
            cfg["optim"]["lr"] == lr
            and cfg["optim"]["batch_size"] == batch
            and cfg["optim"]["weight_decay"] == wd
        ), name
        assert cfg["data"]["crop"] == crop and cfg["loss"]["gamma"] == gamma, name
        assert {e["dataset"]: e["weight"] for e in cfg["data"]["mixture"]} == mixture, name
        assert cfg["optim"]["clip"] == 1.0 and cfg["optim"]["steps"] > 0
        assert cfg["freeze_batchnorm"] == (name != "chairs"), "batch norm is frozen after Chairs"
    assert load_config("sintel_lowlight")["lowlight"]["enabled"] is True


def test_command_line_reports_config_errors(tmp_path):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    result = subprocess.run(
        [sys.executable, "-m", "training.train", "--config", str(tmp_path / "missing.json")],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2 and "no config" in result.stderr
