"""The paper's Table 2 in kind: fine-tune RAFT-small from the authors' checkpoint (a) on
fisheye data only ("finetune") and (b) on a mixture of fisheye and pinhole data ("joint"),
for the same number of steps, then evaluate the untouched checkpoint and both models with
`vkflow eval` on fisheye-converted versions of the shared real pairs (SynWoodScape FV and,
separately, the left mirror camera MVL), Sintel clean, Sintel final and KITTI 2015, and draw
four-panel figures on the real WoodScape and SynWoodScape fisheye images.

    python3 -m training.experiments.fisheye_table2 all --out DIR [--steps 2000]
    python3 -m training.experiments.fisheye_table2 {train,export,convert,eval,figures} --out DIR

Training data is generated (training.synthetic, scene seeds disjoint from every test set):
fisheye scenes seen through the four SynWoodScape cameras, the WoodScape front camera and
the generic lens, and for "joint" also pinhole scenes (65 % / 35 %, the paper's share of
SynWoodScape). Every real pair stays held out. Outputs (checkpoints, exported weights,
converted sets, table, figures) go under --out, outside the repository: weights derived
from the official checkpoint must not be committed.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import time
from pathlib import Path

import cv2
import numpy as np
import torch

from .. import fisheye, flow_io, losses
from ..config import deep_merge, load_config
from ..train import train
from .raft_dark import flow_to_colour, label_panel

REPO = Path(__file__).resolve().parents[2]
SHARED = Path(os.environ.get("VKFLOW_SHARED", REPO.parent / "shared"))
CHECKPOINT = SHARED / "weights" / "raft-small.pth"
FISHEYE = SHARED / "data" / "fisheye"
VKFLOW = Path(os.environ.get("VKFLOW_BIN", REPO / "build" / "cli" / "vkflow"))

TRAIN_CAMERAS = [
    str(FISHEYE / "synwoodscape" / f"{c}.json") for c in ("FV", "MVL", "MVR", "RV")
] + [str(FISHEYE / "woodscape" / "front.json")]
# Test cameras: the front camera and a side camera, at half WoodScape's resolution.
TEST_CAMERAS = {
    "FV": FISHEYE / "synwoodscape" / "FV.json",
    "MVL": FISHEYE / "synwoodscape" / "MVL.json",
}
TEST_SIZE = (640, 483)
PINHOLE_FOV = fisheye.DEFAULT_PINHOLE_FOV
SCENE = {"object_translation": 120.0, "camera_translation": 40.0}
MODELS = ("finetune", "joint")


def run_config(name: str, out: Path, steps: int, seed: int) -> dict:
    fisheye_part = {
        "dataset": "synthetic",
        "weight": 0.65 if name == "joint" else 1.0,
        "args": {
            "size": [256, 352],
            "variant": "fisheye",
            "scene_seed": 3000,
            "scene": SCENE,
            "cameras": TRAIN_CAMERAS,
        },
    }
    mixture = [fisheye_part]
    if name == "joint":
        mixture.append(
            {
                "dataset": "synthetic",
                "weight": 0.35,
                "args": {
                    "size": [256, 352],
                    "variant": "pinhole",
                    "scene_seed": 4000,
                    "scene": SCENE,
                },
            }
        )
    overrides = {
        "name": name,
        "output": str(out / name),
        "seed": seed,
        "threads": 1,
        "device": "auto",
        "model": {"arch": "raft_small", "init": {"authors": str(CHECKPOINT)}},
        "data": {
            "mixture": mixture,
            "crop": [192, 256],
            "augment": {"resize_prob": 0.0, "stretch_prob": 0.0},
            "num_workers": 0,
        },
        "optim": {
            "lr": 4e-5,
            "batch_size": 2,
            "weight_decay": 1e-5,
            "steps": steps,
            "pct_start": 0.05,
        },
        "loss": {"gamma": 0.8, "iters": 8},
        "lowlight": {"enabled": False},
        "validation": {"every": 0, "sets": []},
        "checkpoint_every": 100,
        "log_every": 10,
    }
    return deep_merge(load_config(None), overrides)


def do_train(out: Path, name: str, steps: int, seed: int, resume: bool) -> None:
    if (out / name / "final.pt").exists():
        print(f"{name}: done already")
        return
    began = time.time()
    info = train(run_config(name, out, steps, seed), resume=resume)
    print(f"{name}: {steps} steps in {time.time() - began:.0f} s, last loss {info.get('loss')}")


# --- test sets ------------------------------------------------------------------------

# (set name, `vkflow fisheye-convert --dataset` name, root, sample limit): Sintel's first 4
# samples are its clean pairs with ground truth.
CONVERTED_SOURCES = [
    ("sintel-clean", "sintel", "sintel", 4),
    ("middlebury", "middlebury", "middlebury", None),
    ("chairs", "chairs", "chairs", None),
    ("kitti15", "kitti", "kitti15", None),
]
# Real fisheye images for the figures, each turned by a small rotation (exact flow).
REAL_FISHEYE = [
    ("woodscape_front", "woodscape/front.jpg", "woodscape/front.json"),
    ("synwoodscape_front", "synwoodscape/front.png", "synwoodscape/FV.json"),
    ("synwoodscape_left", "synwoodscape/left.png", "synwoodscape/MVL.json"),
]
ROTATION = (4.0, 2.0)  # yaw, pitch in degrees: 3-8 px at 640 px width


def run(cmd: list, log: Path | None = None) -> str:
    print("$", " ".join(str(c) for c in cmd), flush=True)
    done = subprocess.run([str(c) for c in cmd], capture_output=True, text=True)
    if log is not None:
        with open(log, "a") as f:
            f.write(done.stdout + done.stderr)
    if done.returncode != 0:
        raise RuntimeError(
            f"{cmd[0]} {cmd[1]} failed ({done.returncode}): {done.stderr.strip()[-2000:]}"
        )
    return done.stdout


def do_convert(out: Path) -> None:
    """The fisheye-converted real pairs per test camera, and the rotated real fisheye pairs."""
    width, height = TEST_SIZE
    for cam, calib in TEST_CAMERAS.items():
        for name, kind, root, limit in CONVERTED_SOURCES:
            target = out / "converted" / cam / name
            if target.exists():
                continue
            cmd = [
                VKFLOW,
                "fisheye-convert",
                "--camera",
                calib,
                "--size",
                f"{width}x{height}",
                "--pinhole-fov",
                PINHOLE_FOV,
                "--dataset",
                kind,
                SHARED / "data" / root,
                "-o",
                target,
            ]
            run(cmd + (["--limit", limit] if limit else []), out / "convert.log")
    for name, image, calib in REAL_FISHEYE:
        target = out / "real_fisheye" / name
        if (target / "flow.flo").exists():
            continue
        target.mkdir(parents=True, exist_ok=True)
        img = cv2.resize(
            cv2.imread(str(FISHEYE / image), cv2.IMREAD_COLOR),
            (width, height),
            interpolation=cv2.INTER_AREA,
        )
        camera = fisheye.load_camera(FISHEYE / calib, width, height)
        frame2, flow, valid = fisheye.rotated_view(img, camera, fisheye.rotation_matrix(*ROTATION))
        cv2.imwrite(str(target / "img1.png"), img)
        cv2.imwrite(str(target / "img2.png"), frame2)
        cv2.imwrite(str(target / "valid.png"), valid.astype(np.uint8) * 255)
        flow[~valid] = 1e10
        flow_io.write_flo(target / "flow.flo", flow)


def do_export(out: Path) -> dict[str, Path]:
    """vkflow weight files (float32) of the untouched checkpoint and of each trained model."""
    from ..export import export

    (out / "weights").mkdir(parents=True, exist_ok=True)
    sources = {"official": CHECKPOINT, **{name: out / name / "final.pt" for name in MODELS}}
    files = {}
    for name, source in sources.items():
        files[name] = out / "weights" / f"{name}.safetensors"
        if not files[name].exists():
            export(source, files[name])
    return files


# --- evaluation -----------------------------------------------------------------------

COLUMNS = [
    ("fisheye FV (converted)", "fv"),
    ("fisheye MVL (converted)", "mvl"),
    ("real fisheye, rotated", "real_fisheye"),
    ("Sintel clean", "sintel-clean"),
    ("Sintel final", "sintel-final"),
    ("KITTI 2015", "kitti15"),
]


def do_eval(out: Path) -> str:
    weights = do_export(out)
    names = list(weights)
    jobs = {
        "fv": (["fisheye-converted"], [out / "converted" / "FV"]),
        "mvl": (["fisheye-converted"], [out / "converted" / "MVL"]),
        "real_fisheye": (["fisheye-converted"], [out / "real_fisheye"]),
        "pinhole": (
            ["sintel-clean", "sintel-final", "kitti15"],
            [SHARED / "data" / "sintel", SHARED / "data" / "sintel", SHARED / "data" / "kitti15"],
        ),
    }
    results = {}
    for job, (sets, roots) in jobs.items():
        target = out / "eval" / f"{job}.json"
        target.parent.mkdir(parents=True, exist_ok=True)
        if not target.exists():
            began = time.time()
            run(
                [
                    VKFLOW,
                    "eval",
                    "--weights",
                    *[weights[n] for n in names],
                    "--dataset",
                    *sets,
                    "--root",
                    *roots,
                    "--json",
                    target,
                ],
                out / "eval.log",
            )
            print(f"eval {job}: {time.time() - began:.0f} s", flush=True)
        for row in json.loads(target.read_text())["results"]:
            key = job if job != "pinhole" else row["dataset"]
            results[(Path(row["weights"]).stem, key)] = row
    table = table2(results, names)
    (out / "table2.md").write_text(table)
    print(table)
    return table


def table2(results: dict, names: list[str]) -> str:
    lines = [
        "| model | " + " | ".join(title for title, _ in COLUMNS) + " |",
        "|---|" + "---:|" * len(COLUMNS),
    ]
    for name in names:
        cells = []
        for _, key in COLUMNS:
            row = results.get((name, key))
            if row is None:
                cells.append("–")
            elif key == "kitti15":
                cells.append(f"{row['epe']:.3f} / {100 * row['fl_all']:.1f} %")
            else:
                cells.append(f"{row['epe']:.3f}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    counts = {key: len(row["per_sample"]) for (_, key), row in results.items()}
    legend = ", ".join(f"{title} {counts.get(key, 0)}" for title, key in COLUMNS)
    return (
        "\n".join(lines)
        + "\n\nEnd-point error in px (KITTI: EPE / Fl-all), `vkflow eval`; "
        + f"pairs per column: {legend}.\n"
    )


# --- figures --------------------------------------------------------------------------


def do_figures(out: Path) -> list[Path]:
    """Per real fisheye pair, and for the converted KITTI pair (the largest motion): frame 1 |
    official | finetune | joint, one colour scale (the exact flow's largest motion), pixels
    the camera does not see dimmed, EPE in each label."""
    weights = do_export(out)
    pairs = [(name, out / "real_fisheye" / name) for name, _, _ in REAL_FISHEYE]
    pairs += [
        (f"kitti15_{cam}", out / "converted" / cam / "kitti15" / "000000") for cam in TEST_CAMERAS
    ]
    written = []
    for name, pair in pairs:
        gt = flow_io.read_flo(pair / "flow.flo")
        valid = flow_io.flo_valid(gt)
        gt[~valid] = 0.0
        radius = float(np.linalg.norm(gt[valid], axis=1).max())
        # Dim what the camera does not see (the converted pairs' mask.png; KITTI's ground
        # truth is sparse inside it), else the pixels without exact flow.
        seen = (
            cv2.imread(str(pair / "mask.png"), cv2.IMREAD_GRAYSCALE) > 127
            if (pair / "mask.png").exists()
            else valid
        )
        panels = [cv2.imread(str(pair / "img1.png"))[:, :, ::-1].copy()]
        labels = [f"{name} (max |flow| {radius:.1f} px)"]
        stats = {}
        for model, path in weights.items():
            estimate = out / "figures" / f"{name}_{model}.flo"
            estimate.parent.mkdir(parents=True, exist_ok=True)
            if not estimate.exists():
                run(
                    [
                        VKFLOW,
                        "flow",
                        pair / "img1.png",
                        pair / "img2.png",
                        "--weights",
                        path,
                        "--iters",
                        24,
                        "-o",
                        estimate,
                    ]
                )
            flow = flow_io.read_flo(estimate)
            metrics = losses.flow_metrics_hw(flow, gt, valid)
            stats[model] = metrics
            colour = flow_to_colour(flow, radius)
            colour[~seen] = colour[~seen] // 3
            panels.append(colour)
            labels.append(f"{model}: EPE {metrics['epe']:.2f} px")
        for panel, label in zip(panels, labels):
            label_panel(panel, label, 0.6)
        grid = np.concatenate([np.concatenate(panels[:2], 1), np.concatenate(panels[2:4], 1)], 0)
        path = out / "figures" / f"{name}.png"
        cv2.imwrite(str(path), grid[:, :, ::-1])
        (out / "figures" / f"{name}.json").write_text(json.dumps(stats, indent=1))
        print(path, {m: round(s["epe"], 3) for m, s in stats.items()})
        written.append(path)
    return written


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="python3 -m training.experiments.fisheye_table2",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("stage", choices=["train", "convert", "export", "eval", "figures", "all"])
    parser.add_argument(
        "--out", default="/tmp/vkflow_fisheye_table2", help="output folder, outside the repository"
    )
    parser.add_argument("--steps", type=int, default=1600)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--model", choices=MODELS, help="train only this model (e.g. one per process)"
    )
    parser.add_argument("--resume", action="store_true")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    for needed in (CHECKPOINT, VKFLOW):
        if not needed.exists():
            print(
                f"fisheye_table2: {needed} is missing "
                "(the official checkpoint in ../shared/weights; vkflow: build it)"
            )
            return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.stage in ("train", "all"):
        for name in [args.model] if args.model else MODELS:
            do_train(out, name, args.steps, args.seed, args.resume)
    if args.stage in ("convert", "eval", "figures", "all"):
        do_convert(out)
    if args.stage == "export":
        do_export(out)
    if args.stage in ("eval", "all"):
        do_eval(out)
    if args.stage in ("figures", "all"):
        do_figures(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
