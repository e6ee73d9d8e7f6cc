"""Budgets of a run: CPU seconds, wall clock, model snapshots, time-based checkpoints, and the
low-light pass on every k-th step. They let runs on a loaded machine be compared by CPU time
and long runs stop on their own."""

from datetime import datetime, timedelta, timezone

import pytest
import torch

from training.config import load_config
from training.models import load_trusted
from training.train import parse_utc, train

from .test_train import read_log, tiny_config

MANY = "optim.steps=100000"


def test_a_cpu_budget_ends_the_run_as_a_finished_one(tmp_path):
    cfg = tiny_config(tmp_path, "cpu", MANY, "cpu_budget_s=1.0")
    train(cfg)
    log = read_log(tmp_path / "cpu" / "log.csv")
    cpu = [float(r["cpu_seconds"]) for r in log]
    assert cpu == sorted(cpu) and cpu[0] > 0
    # It stops at the first step past the budget: the row before is under it, the last over.
    assert cpu[-1] >= 1.0 and (len(cpu) < 2 or cpu[-2] < 1.0), cpu[-3:]
    final = load_trusted(tmp_path / "cpu" / "final.pt")
    checkpoint = load_trusted(tmp_path / "cpu" / "checkpoint.pt")
    assert final["step"] == checkpoint["step"] == int(log[-1]["step"]) < 100000
    assert checkpoint["cpu_seconds"] == pytest.approx(cpu[-1], abs=0.01)


def test_cpu_seconds_add_up_over_a_resumed_run(tmp_path):
    first = tiny_config(tmp_path, "parts", "optim.steps=8", "stop_after=4")
    train(first)
    spent = load_trusted(tmp_path / "parts" / "checkpoint.pt")["cpu_seconds"]
    assert spent > 0
    # A budget already spent ends the resumed run after its first step.
    train(tiny_config(tmp_path, "parts", "optim.steps=8", f"cpu_budget_s={spent}"), resume=True)
    log = read_log(tmp_path / "parts" / "log.csv")
    assert [r["step"] for r in log] == ["1", "2", "3", "4", "5"]
    assert float(log[-1]["cpu_seconds"]) > spent


def test_a_stop_time_in_the_past_stops_after_one_step(tmp_path):
    past = (datetime.now(timezone.utc) - timedelta(minutes=1)).strftime("%Y-%m-%dT%H:%M:%S")
    train(tiny_config(tmp_path, "late", MANY, f"stop_at_utc={past}"))
    assert load_trusted(tmp_path / "late" / "final.pt")["step"] == 1


def test_stop_times_are_utc_unless_they_name_a_zone():
    assert parse_utc("1970-01-01T01:00:00") == 3600.0
    assert parse_utc("1970-01-01T01:00:00+01:00") == 0.0
    assert parse_utc(None) is None


def test_a_wall_budget_and_time_based_checkpoints(tmp_path):
    # checkpoint_every_s=0 checkpoints after every step; the wall budget ends the run.
    cfg = tiny_config(tmp_path, "wall", MANY, "wall_budget_s=0.5", "checkpoint_every_s=1e-9")
    train(cfg)
    steps = int(read_log(tmp_path / "wall" / "log.csv")[-1]["step"])
    assert 1 <= steps < 100000
    assert load_trusted(tmp_path / "wall" / "final.pt")["step"] == steps


def test_snapshots_are_kept_at_each_multiple_of_the_cpu_interval(tmp_path):
    train(tiny_config(tmp_path, "snap", MANY, "cpu_budget_s=3.05", "snapshot_every_cpu_s=1"))
    snaps = sorted((tmp_path / "snap" / "snapshots").glob("cpu*.pt"))
    # One per crossed multiple of 1 s, each taken at the first step past it.
    assert [p.name for p in snaps] == ["cpu000001.pt", "cpu000002.pt", "cpu000003.pt"]
    states = [load_trusted(p) for p in snaps]
    for k, state in enumerate(states, start=1):
        assert k <= state["cpu_seconds"] < k + 0.5, state["cpu_seconds"]
    assert states[0]["step"] < states[1]["step"] < states[2]["step"]
    assert set(states[0]["model"]) == set(load_trusted(tmp_path / "snap" / "final.pt")["model"])


def test_the_low_light_pass_on_every_second_step_only(tmp_path):
    cfg = tiny_config(tmp_path, "every", "optim.steps=4", "lowlight.enabled=true")
    cfg["lowlight"]["every"] = 2
    train(cfg)
    loss_b = [float(r["loss_b"]) for r in read_log(tmp_path / "every" / "log.csv")]
    # Rows are steps 1..4, made from step indices 0..3: the pass on indices 0 and 2.
    assert loss_b[0] > 0 and loss_b[2] > 0, loss_b
    assert loss_b[1] == 0 and loss_b[3] == 0, loss_b


def test_the_default_model_stages_continue_from_the_committed_weights():
    stage1 = load_config("default_model_stage1")
    stage2 = load_config("default_model_stage2")
    for cfg in (stage1, stage2):
        assert cfg["model"]["init"]["safetensors"].endswith("weights/default.safetensors")
        assert cfg["threads"] == 1 and cfg["data"]["num_workers"] == 0, "CPU-time budgets"
    variants = {e["args"]["variant"]: e for e in stage2["data"]["mixture"]}
    assert set(variants) == {"pinhole", "fisheye"}
    lenses = [c.rsplit("/", 2)[-2:] for c in variants["fisheye"]["args"]["cameras"]]
    assert lenses == [
        ["synwoodscape", "FV.json"],
        ["synwoodscape", "MVL.json"],
        ["synwoodscape", "MVR.json"],
        ["synwoodscape", "RV.json"],
        ["woodscape", "front.json"],
    ]
    assert stage2["lowlight"]["enabled"] is True
    assert stage1["data"]["crop"] == stage2["data"]["crop"]


def test_snapshot_models_load_into_raft_small(tmp_path):
    # The study evaluates snapshots through torchvision's RAFT-small.
    from training.models import build_model

    model = build_model({"arch": "raft_small"})
    path = tmp_path / "s.pt"
    torch.save({"model": model.state_dict(), "step": 1, "cpu_seconds": 1.0}, path)
    from training.experiments.recipe_study import load_snapshot

    loaded = load_snapshot(path)
    for name, value in model.state_dict().items():
        assert torch.equal(loaded.state_dict()[name], value), name
