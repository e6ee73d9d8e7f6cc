"""Training runs: ``python3 -m training.train --config CFG [--resume] [--set key=value]``.

One process per device; under ``torchrun`` the ranks join a DistributedDataParallel group
(gloo on CPU, nccl on CUDA) and each takes its slice of one global batch per step.
Writes ``<output>/log.csv`` (losses, learning rate, validation EPE), checkpoints
``<output>/checkpoint.pt`` every ``checkpoint_every`` steps and ``<output>/final.pt``.
"""

from __future__ import annotations

import argparse
import csv
import importlib
import json
import math
import os
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from torch import nn
from torch.utils.data import DataLoader

# synthetic is imported for its side effect: it registers the "synthetic" dataset.
from . import augment, datasets, losses, lowlight, models, synthetic  # noqa: F401
from .config import load_config

LOG_FIELDS = [
    "step",
    "loss",
    "loss_s",
    "loss_b",
    "train_epe",
    "lr",
    "seconds",
    "cpu_seconds",
]


# --- setup ----------------------------------------------------------------------------


class Distributed:
    def __init__(self, device_kind: str):
        self.world_size = int(os.environ.get("WORLD_SIZE", "1"))
        self.rank = int(os.environ.get("RANK", "0"))
        self.local_rank = int(os.environ.get("LOCAL_RANK", "0"))
        self.enabled = self.world_size > 1
        if self.enabled and not dist.is_initialized():
            dist.init_process_group(backend="nccl" if device_kind == "cuda" else "gloo")

    @property
    def main(self) -> bool:
        return self.rank == 0

    def barrier(self) -> None:
        if self.enabled:
            dist.barrier()

    def close(self) -> None:
        if self.enabled and dist.is_initialized():
            dist.destroy_process_group()


def pick_device(cfg: dict, local_rank: int) -> torch.device:
    kind = cfg["device"]
    if kind == "auto":
        kind = "cuda" if torch.cuda.is_available() else "cpu"
    if kind == "cuda":
        torch.cuda.set_device(local_rank)
        return torch.device("cuda", local_rank)
    return torch.device("cpu")


def build_estimator(cfg: dict) -> nn.Module:
    """model.arch: raft_small | raft_large, or "package.module:factory" for any estimator."""
    arch = cfg["model"]["arch"]
    if ":" in arch:
        module_name, factory = arch.split(":", 1)
        model = getattr(importlib.import_module(module_name), factory)(
            **cfg["model"].get("args", {})
        )
        init = cfg["model"].get("init") or {}
        if "checkpoint" in init:
            model.load_state_dict(models.load_training_checkpoint(init["checkpoint"]))
        return model
    return models.build_model(cfg["model"])


def build_dataset(
    entry: dict, crop, augment_overrides: dict | None, seed: int
) -> datasets.FlowDataset:
    kind = entry["dataset"]
    if kind not in datasets.DATASETS:
        raise ValueError(f"unknown dataset {kind!r}; expected one of {sorted(datasets.DATASETS)}")
    cls = datasets.DATASETS[kind]
    transform = None
    if crop is not None:
        transform = augment.augmentor_for(
            cls.sparse, tuple(crop), **(augment_overrides or {}), **entry.get("augment", {})
        )
    ds = cls(entry.get("root"), **entry.get("args", {}), transform=transform, seed=seed)
    if len(ds) == 0:
        raise ValueError(f"dataset {kind} at {entry.get('root')} has no samples")
    return ds


def build_mixture(cfg: dict) -> datasets.Mixture:
    data = cfg["data"]
    if not data["mixture"]:
        raise ValueError("data.mixture is empty: name at least one dataset")
    parts = [
        build_dataset(e, data["crop"], data.get("augment"), cfg["seed"]) for e in data["mixture"]
    ]
    return datasets.Mixture(parts, [float(e.get("weight", 1.0)) for e in data["mixture"]])


def build_optimizer(cfg: dict, model: nn.Module):
    opt_cfg = cfg["optim"]
    optimizer = torch.optim.AdamW(
        model.parameters(),
        lr=opt_cfg["lr"],
        weight_decay=opt_cfg["weight_decay"],
        eps=opt_cfg["eps"],
    )
    # Extra steps past the end keep the one-cycle schedule from reaching exactly zero.
    scheduler = torch.optim.lr_scheduler.OneCycleLR(
        optimizer,
        max_lr=opt_cfg["lr"],
        total_steps=opt_cfg["steps"] + 100,
        pct_start=opt_cfg["pct_start"],
        cycle_momentum=False,
        anneal_strategy=opt_cfg["anneal"],
    )
    return optimizer, scheduler


def make_scaler(enabled: bool):
    amp = getattr(torch, "amp", None)
    if amp is not None and hasattr(amp, "GradScaler"):
        return amp.GradScaler("cuda", enabled=enabled)
    return torch.cuda.amp.GradScaler(enabled=enabled)


def unwrap(model: nn.Module) -> nn.Module:
    return model.module if isinstance(model, nn.parallel.DistributedDataParallel) else model


# --- one step -------------------------------------------------------------------------


def step_generator(seed: int, step: int, rank: int) -> torch.Generator:
    return torch.Generator().manual_seed(
        int(np.random.default_rng([seed, step, rank, 3]).integers(2**62))
    )


def compute_loss(model, batch, cfg, degrader, generator, autocast_ctx) -> tuple[torch.Tensor, dict]:
    img1, img2, flow_gt, valid = batch["img1"], batch["img2"], batch["flow"], batch["valid"]
    loss_cfg = cfg["loss"]
    n = img1.shape[0]
    if degrader is not None:
        dark1, dark2 = degrader(img1, img2, generator)
        # Both passes in one batch: one forward, and DDP sees a single call per step.
        img1, img2 = torch.cat([img1, dark1]), torch.cat([img2, dark2])
    with autocast_ctx():
        predictions = model(models.normalize(img1), models.normalize(img2), loss_cfg["iters"])

    def seq(preds):
        return losses.sequence_loss(preds, flow_gt, valid, loss_cfg["gamma"], loss_cfg["max_flow"])

    if degrader is None:
        loss_s = seq(predictions)
        loss_b = torch.zeros_like(loss_s)
        final = predictions[-1]
    else:
        clean = [p[:n] for p in predictions]
        dark = [p[n:] for p in predictions]
        mode = degrader.cfg.supervise
        loss_s = (
            0.5 * (seq(clean) + seq(dark))
            if mode == "both"
            else seq(clean if mode == "clean" else dark)
        )
        target = clean[-1].detach() if degrader.cfg.stop_grad_clean else clean[-1]
        loss_b = losses.brightness_loss(target, dark[-1])
        final = clean[-1]
    weight = degrader.cfg.weight if degrader is not None else 0.0
    loss = loss_s + weight * loss_b
    with torch.no_grad():
        epe = losses.flow_metrics(final.detach(), flow_gt, valid)["epe"]
    return loss, {
        "loss": float(loss),
        "loss_s": float(loss_s),
        "loss_b": float(loss_b),
        "train_epe": epe,
    }


# --- validation -----------------------------------------------------------------------


@torch.no_grad()
def validate(model: nn.Module, cfg: dict, device: torch.device) -> dict[str, float]:
    results = {}
    if not cfg["validation"]["sets"]:
        return results
    model.eval()
    for entry in cfg["validation"]["sets"]:
        ds = build_dataset(entry, None, None, cfg["seed"])
        limit = min(len(ds), int(entry.get("max_samples", len(ds))))
        epes = []
        for i in range(limit):
            sample = ds[i]
            flow = models.estimate(
                model,
                sample["img1"][None].to(device),
                sample["img2"][None].to(device),
                entry.get("iters", cfg["validation"]["iters"]),
                bottom_only=ds.sparse,
            )
            epes.append(
                losses.flow_metrics(flow.cpu(), sample["flow"][None], sample["valid"][None])["epe"]
            )
        results[f"val_{entry.get('name', entry['dataset'])}_epe"] = float(np.nanmean(epes))
    model.train()
    if cfg["freeze_batchnorm"]:
        models.freeze_batchnorm(model)
    return results


# --- logging and checkpoints ----------------------------------------------------------


class Progress:
    """A dependency-free progress line: redrawn in place on a terminal, else every 10 %."""

    def __init__(self, total: int, start: int, enabled: bool):
        self.total, self.start, self.enabled = total, start, enabled
        self.began = time.time()
        self.tty = sys.stderr.isatty()
        self.last_tenth = -1

    def update(self, step: int, info: dict) -> None:
        if not self.enabled:
            return
        done = step - self.start
        rate = done / max(time.time() - self.began, 1e-9)
        eta = (self.total - step) / max(rate, 1e-9)
        width = 30
        filled = int(width * step / max(self.total, 1))
        line = (
            f"[{'#' * filled}{'.' * (width - filled)}] {step}/{self.total} "
            f"loss {info['loss']:.4f} epe {info['train_epe']:.3f} {rate:.2f} it/s "
            f"eta {eta / 60:.1f} min"
        )
        tenth = int(10 * step / max(self.total, 1))
        if self.tty:
            print("\r" + line, end="", file=sys.stderr, flush=True)
        elif tenth != self.last_tenth or step == self.total:
            print(line, file=sys.stderr, flush=True)
        self.last_tenth = tenth

    def close(self) -> None:
        if self.enabled and self.tty:
            print(file=sys.stderr)


class CsvLog:
    def __init__(self, path: Path, fields: list[str], resume_step: int | None):
        self.path, self.fields = path, fields
        rows = []
        if resume_step is not None and path.exists():
            with open(path) as f:
                rows = [r for r in csv.DictReader(f) if int(r["step"]) <= resume_step]
        # Rows past the checkpoint belong to the interrupted attempt and are re-done.
        with open(path, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
            writer.writeheader()
            writer.writerows(rows)

    def write(self, row: dict) -> None:
        with open(self.path, "a", newline="") as f:
            csv.DictWriter(f, fieldnames=self.fields, extrasaction="ignore").writerow(
                {k: row.get(k, "") for k in self.fields}
            )


def save_checkpoint(
    path: Path, model, optimizer, scheduler, scaler, step: int, cfg: dict, cpu_seconds: float = 0.0
) -> None:
    state = {
        "model": unwrap(model).state_dict(),
        "optimizer": optimizer.state_dict(),
        "scheduler": scheduler.state_dict(),
        "scaler": scaler.state_dict(),
        "step": step,
        "config": cfg,
        "cpu_seconds": cpu_seconds,
    }
    tmp = path.with_suffix(".tmp")
    torch.save(state, tmp)
    os.replace(tmp, path)  # never leave a half-written checkpoint behind


def parse_utc(text: str | None) -> float | None:
    """``stop_at_utc``: an ISO time ("2026-12-16T20:05:00"; UTC unless it names a zone)."""
    if not text:
        return None
    moment = datetime.fromisoformat(str(text))
    if moment.tzinfo is None:
        moment = moment.replace(tzinfo=timezone.utc)
    return moment.timestamp()


class Budget:
    """The run's clocks. CPU seconds are this process's user + system time (all its torch
    threads), summed over resumed attempts, so budgets compare runs on a loaded machine;
    they do not see DataLoader worker processes (use num_workers 0 for CPU budgets)."""

    def __init__(self, cfg: dict, cpu_before: float):
        self.cpu_before = cpu_before
        self.cpu_start = time.process_time()
        self.cpu_limit = cfg.get("cpu_budget_s")
        self.wall_stop = parse_utc(cfg.get("stop_at_utc"))
        self.wall_limit = cfg.get("wall_budget_s")
        self.began = time.time()

    @property
    def cpu_seconds(self) -> float:
        return self.cpu_before + time.process_time() - self.cpu_start

    def exhausted(self, cpu_seconds: float) -> str | None:
        """Judged on the CPU seconds the step logged, so the log shows why the run ended."""
        if self.cpu_limit is not None and cpu_seconds >= float(self.cpu_limit):
            return "cpu_budget_s"
        if self.wall_limit is not None and time.time() - self.began >= float(self.wall_limit):
            return "wall_budget_s"
        if self.wall_stop is not None and time.time() >= self.wall_stop:
            return "stop_at_utc"
        return None


# --- the run --------------------------------------------------------------------------


def train(cfg: dict, resume: bool = False) -> dict:
    if cfg.get("threads"):
        torch.set_num_threads(int(cfg["threads"]))
    device_kind = (
        "cuda"
        if cfg["device"] == "cuda" or (cfg["device"] == "auto" and torch.cuda.is_available())
        else "cpu"
    )
    ddp = Distributed(device_kind)
    device = pick_device(cfg, ddp.local_rank)
    out = Path(cfg["output"])
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(cfg["seed"])

    model = build_estimator(cfg).to(device)
    model.train()
    if cfg["freeze_batchnorm"]:
        models.freeze_batchnorm(model)
    optimizer, scheduler = build_optimizer(cfg, model)
    use_amp = bool(cfg["amp"]) and device.type == "cuda"
    scaler = make_scaler(use_amp)

    start = 0
    cpu_before = 0.0
    checkpoint_path = out / "checkpoint.pt"
    if resume and checkpoint_path.exists():
        state = models.load_trusted(checkpoint_path, map_location=device)
        model.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        scheduler.load_state_dict(state["scheduler"])
        scaler.load_state_dict(state["scaler"])
        start = int(state["step"])
        cpu_before = float(state.get("cpu_seconds", 0.0))
    if ddp.enabled:
        model = nn.parallel.DistributedDataParallel(
            model, device_ids=[device.index] if device.type == "cuda" else None
        )

    steps = int(cfg["optim"]["steps"])
    mixture = build_mixture(cfg)
    sampler = datasets.StepBatchSampler(
        mixture,
        int(cfg["optim"]["batch_size"]),
        start,
        steps,
        cfg["seed"],
        ddp.rank,
        ddp.world_size,
    )
    workers = int(cfg["data"]["num_workers"])
    loader = DataLoader(
        mixture,
        batch_sampler=sampler,
        num_workers=workers,
        pin_memory=device.type == "cuda",
        persistent_workers=False,
    )

    degrader = None
    if cfg["lowlight"].get("enabled"):
        degrader = lowlight.LowLightDegrader(lowlight.LowLightConfig.from_dict(cfg["lowlight"]))

    if use_amp:

        def autocast_ctx():
            return torch.autocast(device_type="cuda", dtype=torch.float16)

    else:
        import contextlib

        autocast_ctx = contextlib.nullcontext

    val_fields = [f"val_{e.get('name', e['dataset'])}_epe" for e in cfg["validation"]["sets"]]
    log = (
        CsvLog(out / "log.csv", LOG_FIELDS + val_fields, start if resume else None)
        if ddp.main
        else None
    )
    if ddp.main:
        with open(out / "config.json", "w") as f:
            json.dump(cfg, f, indent=2)
    progress = Progress(steps, start, ddp.main)
    began = time.time()
    budget = Budget(cfg, cpu_before)
    snapshot_every = cfg.get("snapshot_every_cpu_s")
    next_snapshot = (
        (math.floor(cpu_before / float(snapshot_every)) + 1) * float(snapshot_every)
        if snapshot_every
        else math.inf
    )
    checkpoint_every_s = cfg.get("checkpoint_every_s")
    last_checkpoint = time.time()
    stopped_by = None
    info: dict = {}
    step = start
    for batch in loader:
        batch = {k: v.to(device, non_blocking=True) for k, v in batch.items()}
        generator = step_generator(cfg["seed"], step, ddp.rank)
        # lowlight.every = k: the degraded second pass on every k-th step only (its cost).
        step_degrader = degrader if step % int(cfg["lowlight"].get("every", 1)) == 0 else None
        loss, info = compute_loss(model, batch, cfg, step_degrader, generator, autocast_ctx)
        if not math.isfinite(float(loss)):
            raise FloatingPointError(f"non-finite loss at step {step}")
        optimizer.zero_grad(set_to_none=True)
        scaler.scale(loss).backward()
        scaler.unscale_(optimizer)
        nn.utils.clip_grad_norm_(model.parameters(), cfg["optim"]["clip"])
        scaler.step(optimizer)
        scaler.update()
        scheduler.step()
        step += 1
        cpu_seconds = budget.cpu_seconds
        info.update(
            step=step,
            lr=scheduler.get_last_lr()[0],
            seconds=round(time.time() - began, 2),
            cpu_seconds=round(cpu_seconds, 6),
        )
        # Budgets end a run early as a completed one (final.pt); every rank must agree.
        stopped_by = budget.exhausted(cpu_seconds) if ddp.main else None
        if ddp.enabled:
            flag = torch.tensor([1.0 if stopped_by else 0.0], device=device)
            dist.broadcast(flag, 0)
            stopped_by = stopped_by or ("budget" if float(flag) > 0 else None)
        ending = step == steps or stopped_by is not None
        if ddp.main:
            val_due = cfg["validation"]["every"] and step % int(cfg["validation"]["every"]) == 0
            if val_due or ending:
                info.update(validate(unwrap(model), cfg, device))
            if step % int(cfg["log_every"]) == 0 or ending or val_due:
                log.write(info)
            progress.update(step, info)
            if cpu_seconds >= next_snapshot:
                snapshots = out / "snapshots"
                snapshots.mkdir(exist_ok=True)
                torch.save(
                    {"model": unwrap(model).state_dict(), "step": step, "cpu_seconds": cpu_seconds},
                    snapshots / f"cpu{int(next_snapshot):06d}.pt",
                )
                while next_snapshot <= cpu_seconds:
                    next_snapshot += float(snapshot_every)
            stopping = cfg.get("stop_after") is not None and step >= int(cfg["stop_after"])
            time_due = checkpoint_every_s and time.time() - last_checkpoint >= checkpoint_every_s
            if step % int(cfg["checkpoint_every"]) == 0 or ending or stopping or time_due:
                save_checkpoint(
                    checkpoint_path, model, optimizer, scheduler, scaler, step, cfg, cpu_seconds
                )
                last_checkpoint = time.time()
        ddp.barrier()
        if cfg.get("stop_after") is not None and step >= int(cfg["stop_after"]):
            # An interruption on purpose (tests of --resume): checkpointed, no final.pt.
            progress.close()
            ddp.close()
            return info
        if stopped_by is not None:
            break
    progress.close()
    if stopped_by is not None and ddp.main:
        print(f"training: stopped at step {step} by {stopped_by}", file=sys.stderr)
    if ddp.main:
        torch.save(
            {"model": unwrap(model).state_dict(), "step": step, "config": cfg}, out / "final.pt"
        )
    if cfg.get("save_rank_params"):
        torch.save(unwrap(model).state_dict(), out / f"params_rank{ddp.rank}.pt")
    ddp.close()
    return info


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python3 -m training.train",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--config",
        required=True,
        help="JSON file, or a name in training/configs "
        "(chairs, things, sintel, finetune_w, joint_w)",
    )
    parser.add_argument(
        "--resume", action="store_true", help="continue from <output>/checkpoint.pt"
    )
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config entry, e.g. optim.steps=100",
    )
    args = parser.parse_args(argv)
    try:
        cfg = load_config(args.config, args.overrides)
        train(cfg, resume=args.resume)
    except (FileNotFoundError, ValueError, ImportError) as err:
        print(f"training: error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
