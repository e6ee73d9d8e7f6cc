"""Which recipe continues the default model fastest? EPE against CPU time (issue 17, item 1).

Every recipe starts from the committed ``weights/default.safetensors``, uses the same seed,
runs on one thread with the data generated in the training process (so process CPU time
covers generation, augmentation and the step), and stops after the same CPU budget. Model
snapshots are kept every ``--snapshot`` CPU seconds and evaluated afterwards on the same
held-out sets, with torchvision's RAFT on the snapshot:

- ``generated``: 8 pinhole scenes of the generator at 256×320 (default scene statistics),
  scene seed 555, disjoint from the training seed 1000; 12 iterations; mean per-scene EPE.
- ``sintel_half``: the 4 shared Sintel clean pairs at half resolution (218×512, flow
  halved; area downsampling); 12 iterations; EPE pooled over all pixels, in half-resolution
  pixels (about half of the full-resolution value).

::

    python3 -m training.experiments.recipe_study profile --out DIR
    python3 -m training.experiments.recipe_study train RECIPE --out DIR [--budget 900]
    python3 -m training.experiments.recipe_study eval --out DIR      # table.md, results.json

Run the trainings under ``nice -n 19`` with ``OMP_NUM_THREADS=1``; outputs stay under DIR.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from .. import models, synthetic
from ..config import REPO_ROOT, load_config
from ..train import build_mixture, compute_loss, train

DEFAULT_WEIGHTS = REPO_ROOT / "weights" / "default.safetensors"
SHARED = Path(os.environ.get("VKFLOW_SHARED", REPO_ROOT.parent / "shared"))
HELD_OUT_SEED = 555
HELD_OUT_SIZE = (256, 320)
HELD_OUT_COUNT = 8
EVAL_ITERS = 12

# Overrides of training/configs/default_model.json; all continue from the committed weights.
COMMON = [
    "threads=1",
    "data.num_workers=0",
    "log_every=5",
    "checkpoint_every=1000000",
    "optim.pct_start=0.05",
]
EASY_SCENE = {
    "object_translation": 100.0,
    "camera_translation": 30.0,
    "objects": [2, 6],
}
RECIPES: dict[str, dict] = {
    "a_today": {
        "what": "today's recipe continued: 224×288 crops, batch 3, 8 iterations, low-light pass",
        "set": ["optim.lr=0.0002"],
    },
    "b_small": {
        "what": "160×224 crops, batch 4, 6 iterations, low-light pass",
        "set": ["optim.lr=0.0002", "data.crop=[160,224]", "optim.batch_size=4", "loss.iters=6"],
    },
    "c_small_easy": {
        "what": "as b, low-light pass off, easier motion (objects 2–6, motion ×0.63)",
        "set": [
            "optim.lr=0.0002",
            "data.crop=[160,224]",
            "optim.batch_size=4",
            "loss.iters=6",
            "lowlight.enabled=false",
        ],
        "scene": EASY_SCENE,
    },
    "d_today_nolowlight": {
        "what": "as a, low-light pass off",
        "set": ["optim.lr=0.0002", "lowlight.enabled=false"],
    },
}


def recipe_config(name: str, out: Path, steps: int, budget: float | None, snapshot: float):
    recipe = RECIPES[name]
    overrides = COMMON + recipe["set"] + [f"name={name}", f"output={out / name}"]
    overrides.append(f"optim.steps={steps}")
    if budget is not None:
        overrides.append(f"cpu_budget_s={budget}")
    overrides.append(f"snapshot_every_cpu_s={snapshot}")
    cfg = load_config("default_model", overrides)
    cfg["model"]["init"] = {"safetensors": str(DEFAULT_WEIGHTS)}
    if "scene" in recipe:
        for entry in cfg["data"]["mixture"]:
            entry["args"]["scene"] = {**entry["args"].get("scene", {}), **recipe["scene"]}
    return cfg


def seconds_per_step(cfg: dict, steps: int = 3) -> dict:
    """CPU seconds of data (generation + augmentation) and of the training step (forward,
    backward, optimiser), measured on the recipe's own batches after one warm-up step."""
    torch.set_num_threads(1)
    torch.manual_seed(cfg["seed"])
    model = models.build_model(cfg["model"])
    model.train()
    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-6)
    mixture = build_mixture(cfg)
    from .. import lowlight

    degrader = None
    if cfg["lowlight"].get("enabled"):
        degrader = lowlight.LowLightDegrader(lowlight.LowLightConfig.from_dict(cfg["lowlight"]))
    import contextlib

    batch_size = int(cfg["optim"]["batch_size"])
    data_s, step_s = [], []
    for step in range(steps + 1):
        t0 = time.process_time()
        items = [mixture[(step * batch_size + i, step)] for i in range(batch_size)]
        batch = {k: torch.stack([it[k] for it in items]) for k in items[0]}
        t1 = time.process_time()
        loss, _ = compute_loss(
            model, batch, cfg, degrader, torch.Generator().manual_seed(step), contextlib.nullcontext
        )
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        t2 = time.process_time()
        if step > 0:
            data_s.append(t1 - t0)
            step_s.append(t2 - t1)
    return {"data_s": float(np.mean(data_s)), "step_s": float(np.mean(step_s))}


# --- held-out sets --------------------------------------------------------------------


def held_out_generated() -> list[dict]:
    cfg = synthetic.SceneConfig(height=HELD_OUT_SIZE[0], width=HELD_OUT_SIZE[1])
    pairs = []
    for index in range(HELD_OUT_COUNT):
        s = synthetic.generate(HELD_OUT_SEED, index, cfg, "pinhole")
        pairs.append(
            {
                "img1": torch.from_numpy(s["img1"]).permute(2, 0, 1).float() / 255.0,
                "img2": torch.from_numpy(s["img2"]).permute(2, 0, 1).float() / 255.0,
                "flow": torch.from_numpy(s["flow"]).permute(2, 0, 1).float(),
                "valid": torch.from_numpy(s["valid"]),
            }
        )
    return pairs


def held_out_sintel_half() -> list[dict]:
    from ..datasets import MpiSintel

    root = SHARED / "data" / "sintel"
    if not root.exists():
        return []
    ds = MpiSintel(root, passes=("clean",))
    pairs = []
    for i in range(len(ds)):
        s = ds[i]

        def half(t):
            return F.interpolate(t[None], scale_factor=0.5, mode="area")[0]

        pairs.append(
            {
                "img1": half(s["img1"]),
                "img2": half(s["img2"]),
                "flow": half(s["flow"]) * 0.5,
                "valid": torch.ones(s["flow"].shape[1] // 2, s["flow"].shape[2] // 2, dtype=bool),
            }
        )
    return pairs


@torch.no_grad()
def evaluate(model, sets: dict[str, list[dict]]) -> dict[str, float]:
    """model: a RAFT, or "zero" for zero flow."""
    if model != "zero":
        model.eval()
    out = {}
    for name, pairs in sets.items():
        if not pairs:
            continue
        per_pair, pooled, pixels = [], 0.0, 0
        for p in pairs:
            if model == "zero":
                flow = torch.zeros_like(p["flow"])[None]
            else:
                flow = models.estimate(model, p["img1"][None], p["img2"][None], EVAL_ITERS)
            err = torch.linalg.norm(flow[0] - p["flow"], dim=0)[p["valid"]]
            per_pair.append(float(err.mean()))
            pooled += float(err.sum())
            pixels += int(err.numel())
        out[name] = pooled / pixels if name.startswith("sintel") else float(np.mean(per_pair))
    return out


def load_snapshot(path: Path):
    model = models.build_model({"arch": "raft_small"})
    model.load_state_dict(models.load_training_checkpoint(path))
    return model


# --- commands -------------------------------------------------------------------------


def cmd_profile(args) -> int:
    torch.set_num_threads(1)
    rows = {}
    for name in args.recipes or list(RECIPES):
        cfg = recipe_config(name, args.out, 100, None, 1e9)
        rows[name] = seconds_per_step(cfg)
        print(name, json.dumps(rows[name]), flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "profile.json").write_text(json.dumps(rows, indent=2))
    return 0


def cmd_train(args) -> int:
    torch.set_num_threads(1)
    per_step = args.seconds_per_step
    if per_step is None:
        profile = seconds_per_step(recipe_config(args.recipe, args.out, 100, None, 1e9), 2)
        per_step = profile["data_s"] + profile["step_s"]
    # The one-cycle schedule is sized to end with the CPU budget.
    steps = max(10, int(args.budget / per_step))
    print(f"{args.recipe}: {per_step:.2f} CPU s/step -> {steps} steps", flush=True)
    cfg = recipe_config(args.recipe, args.out, steps, args.budget, args.snapshot)
    train(cfg, resume=args.resume)
    return 0


def cached(path: Path, compute) -> dict:
    """Each model's result is kept beside it, so evaluations can run while training goes on."""
    if path.exists():
        return json.loads(path.read_text())
    result = compute()
    path.write_text(json.dumps(result))
    return result


def cmd_eval(args) -> int:
    torch.set_num_threads(1)
    sets_cache: dict = {}

    def sets():
        if not sets_cache:
            sets_cache["generated"] = held_out_generated()
            sets_cache["sintel_half"] = held_out_sintel_half()
        return sets_cache

    args.out.mkdir(parents=True, exist_ok=True)
    results: dict = {"zero": cached(args.out / "zero_eval.json", lambda: evaluate("zero", sets()))}

    def start_model():
        init = {"safetensors": str(DEFAULT_WEIGHTS)}
        return evaluate(models.build_model({"arch": "raft_small", "init": init}), sets())

    results["start"] = cached(args.out / "start_eval.json", start_model)
    print("zero", results["zero"], "start", results["start"], flush=True)
    for name in args.recipes or list(RECIPES):
        snaps = sorted((args.out / name / "snapshots").glob("cpu*.pt"))
        final = args.out / name / "final.pt"
        rows = []
        for path in snaps + ([final] if final.exists() else []):
            state = models.load_trusted(path)
            if rows and int(state["step"]) == rows[-1]["step"]:
                continue  # final.pt taken at the step of the last snapshot
            row = {
                "file": path.name,
                "step": int(state["step"]),
                "cpu_s": float(state.get("cpu_seconds", 0.0)),
            }
            if path == final:
                log = (args.out / name / "log.csv").read_text().strip().splitlines()
                row["cpu_s"] = float(log[-1].split(",")[7])
            result_path = path.with_suffix(".eval.json")
            row.update(cached(result_path, lambda: evaluate(load_snapshot(path), sets())))
            rows.append(row)
            print(name, row, flush=True)
        results[name] = rows
    (args.out / "results.json").write_text(json.dumps(results, indent=2))
    (args.out / "table.md").write_text(markdown(results))
    print(markdown(results))
    return 0


def markdown(results: dict) -> str:
    lines = [
        "| recipe | step | CPU s | generated EPE | Sintel clean ½ EPE |",
        "|---|---:|---:|---:|---:|",
        f"| zero flow | | | {results['zero']['generated']:.3f} | "
        f"{results['zero'].get('sintel_half', float('nan')):.3f} |",
        f"| committed default (start) | 0 | 0 | {results['start']['generated']:.3f} | "
        f"{results['start'].get('sintel_half', float('nan')):.3f} |",
    ]
    for name, rows in results.items():
        if name in ("zero", "start"):
            continue
        for r in rows:
            lines.append(
                f"| {name} | {r['step']} | {r['cpu_s']:.0f} | {r['generated']:.3f} | "
                f"{r.get('sintel_half', float('nan')):.3f} |"
            )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python3 -m training.experiments.recipe_study")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("profile")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--recipes", nargs="*")
    t = sub.add_parser("train")
    t.add_argument("recipe", choices=sorted(RECIPES))
    t.add_argument("--out", type=Path, required=True)
    t.add_argument("--budget", type=float, default=900.0, help="CPU seconds")
    t.add_argument("--snapshot", type=float, default=300.0, help="CPU seconds between snapshots")
    t.add_argument("--seconds-per-step", type=float, help="skip the calibration")
    t.add_argument("--resume", action="store_true")
    e = sub.add_parser("eval")
    e.add_argument("--out", type=Path, required=True)
    e.add_argument("--recipes", nargs="*")
    args = parser.parse_args(argv)
    return {"profile": cmd_profile, "train": cmd_train, "eval": cmd_eval}[args.command](args)


if __name__ == "__main__":
    sys.exit(main())
