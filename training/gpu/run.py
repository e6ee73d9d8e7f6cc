"""The prepared GPU run of the default model (``training/gpu/train_default.sh``).

``train``: ``configs/default_model_gpu.json`` (the stage-2 mixture with fisheye lenses and the
low-light pass; batch 12, 256×352 crops, 12 iterations, AMP) from the committed F16 weights,
checkpointing every minute and stopping on its own after ``--seconds`` of wall time; it
resumes from ``<work>/checkpoint.pt`` when one is there. ``export``: the newest of
``final.pt`` / ``checkpoint.pt`` as F16 safetensors, plus the log, into ``--out``.

``--smoke`` runs the same code path on the CPU for a few tiny steps (the test suite's check).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

import torch

from ..config import REPO_ROOT, load_config
from ..export import export
from ..train import train

SMOKE = [
    "device=cpu",
    "threads=1",
    "optim.steps=2",
    "optim.batch_size=2",
    "data.crop=[128,192]",
    "data.num_workers=0",
    "loss.iters=2",
    "log_every=1",
]
WEIGHTS_NAME = "default_gpu_f16.safetensors"


def gpu_config(work: Path, seconds: float, init: Path, smoke: bool) -> dict:
    overrides = [f"output={work}", f"wall_budget_s={seconds}"] + (SMOKE if smoke else [])
    cfg = load_config("default_model_gpu", overrides)
    cfg["model"]["init"] = {"safetensors": str(init)}
    for entry in cfg["data"]["mixture"]:
        cameras = entry.get("args", {}).get("cameras")
        if cameras and not all(Path(c).exists() for c in cameras):
            # A device machine may lack the shared data: the generic fisheye lens then.
            print("gpu run: lens calibrations missing, fisheye scenes use the default lens")
            del entry["args"]["cameras"]
    return cfg


def cmd_train(args) -> int:
    if not args.smoke and not torch.cuda.is_available():
        print("gpu run: no CUDA device (use --smoke for the CPU check)", file=sys.stderr)
        return 2
    cfg = gpu_config(args.work, args.seconds, args.init, args.smoke)
    if torch.cuda.is_available() and not args.smoke:
        print(f"gpu run: {torch.cuda.get_device_name(0)}, torch {torch.__version__}", flush=True)
    train(cfg, resume=(args.work / "checkpoint.pt").exists())
    return 0


def cmd_export(args) -> int:
    candidates = [p for p in (args.work / "final.pt", args.work / "checkpoint.pt") if p.exists()]
    if not candidates:
        print(f"gpu run: no checkpoint under {args.work}", file=sys.stderr)
        return 1
    newest = max(candidates, key=lambda p: p.stat().st_mtime)
    args.out.mkdir(parents=True, exist_ok=True)
    export(newest, args.out / WEIGHTS_NAME, fp16=True)
    for name in ("log.csv", "config.json"):
        if (args.work / name).exists():
            shutil.copy(args.work / name, args.out / name)
    step = int(torch.load(str(newest), map_location="cpu", weights_only=False)["step"])
    summary = {"checkpoint": newest.name, "step": step, "weights": WEIGHTS_NAME}
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(f"gpu run: exported step {step} from {newest.name} to {args.out / WEIGHTS_NAME}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python3 -m training.gpu.run", description=__doc__)
    parser.add_argument("command", choices=("train", "export"))
    parser.add_argument("--work", type=Path, required=True, help="checkpoints (large files)")
    parser.add_argument("--out", type=Path, help="export: weights and log (small files)")
    parser.add_argument("--seconds", type=float, default=450.0, help="train: wall budget")
    parser.add_argument("--init", type=Path, default=REPO_ROOT / "weights" / "default.safetensors")
    parser.add_argument("--smoke", action="store_true", help="a few tiny CPU steps")
    args = parser.parse_args(argv)
    if args.command == "export" and args.out is None:
        parser.error("export needs --out")
    return cmd_train(args) if args.command == "train" else cmd_export(args)


if __name__ == "__main__":
    sys.exit(main())
