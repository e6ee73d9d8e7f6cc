"""The RAFT-Dark experiment: fine-tune RAFT-small from the authors' checkpoint with and
without the low-light framework for the same number of steps, then evaluate both and the
untouched checkpoint on the real pairs with GT in ../shared/data, clean and as synthetic
night versions (darkened, locally lit, blurred, noisy; GT unchanged), with fixed seeds.

    python3 -m training.experiments.raft_dark all --out /tmp/vkflow_raft_dark [--steps 1000]
    python3 -m training.experiments.raft_dark {train,eval,figures} --out ...

Training data: the FlyingChairs and Middlebury excerpts (9 pairs, RAFT augmentations,
192×256 crops). Sintel and KITTI are held out; the table marks which rows were seen in
training. Outputs (checkpoints, table, figures) go under --out, outside the repository:
weights derived from the official checkpoint must not be committed.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import time
from pathlib import Path

import cv2
import numpy as np
import torch

from .. import datasets, losses, lowlight, models
from ..config import load_config
from ..train import train

SHARED = Path(
    os.environ.get("VKFLOW_SHARED", Path(__file__).resolve().parents[2].parent / "shared")
)
CHECKPOINT = SHARED / "weights" / "raft-small.pth"

# Degradation of the evaluation's night versions: darker and always blurred and noisy,
# unlike the training draws (which leave half the pairs noise-free, for example).
NIGHT_EVAL = {
    "darken": {"prob": 1.0, "k_range": [0.03, 0.12], "reamplify": False},
    "cow": {"prob": 1.0, "gain_range": [2.0, 4.0]},
    "blur": {"prob": 1.0, "kernel_sizes": [7, 9, 11, 13], "intensity_range": [0.3, 0.7]},
    "noise": {"prob": 1.0},
}

# The low-light training pass: the framework's defaults plus a global darkening on half
# of the pairs, so the second pass also covers under-exposure.
LOWLIGHT_TRAIN = {
    "enabled": True,
    "darken": {"prob": 0.5, "k_range": [0.05, 1.0], "reamplify": False},
}


def run_config(name: str, out: Path, steps: int, lowlight_on: bool, seed: int) -> dict:
    overrides = {
        "name": name,
        "output": str(out / name),
        "seed": seed,
        "threads": 1,
        "device": "auto",
        "model": {"arch": "raft_small", "init": {"authors": str(CHECKPOINT)}},
        "data": {
            "mixture": [
                {"dataset": "chairs", "root": str(SHARED / "data" / "chairs"), "weight": 0.5},
                {
                    "dataset": "middlebury",
                    "root": str(SHARED / "data" / "middlebury"),
                    "weight": 0.5,
                },
            ],
            "crop": [192, 256],
            "num_workers": 0,
        },
        "optim": {
            "lr": 2e-5,
            "batch_size": 1,
            "weight_decay": 1e-5,
            "steps": steps,
            "pct_start": 0.05,
        },
        "loss": {"gamma": 0.8, "iters": 12},
        "lowlight": LOWLIGHT_TRAIN if lowlight_on else {"enabled": False},
        "validation": {"every": 0, "sets": []},
        "checkpoint_every": 200,
        "log_every": 10,
    }
    cfg = load_config(None)
    from ..config import deep_merge

    return deep_merge(cfg, overrides)


def do_train(out: Path, steps: int, seed: int, resume: bool) -> None:
    for name, on in (("finetune_plain", False), ("finetune_lowlight", True)):
        if (out / name / "final.pt").exists():
            print(f"{name}: done already")
            continue
        began = time.time()
        info = train(run_config(name, out, steps, on, seed), resume=resume)
        print(f"{name}: {steps} steps in {time.time() - began:.0f} s, last loss {info.get('loss')}")


# --- evaluation -----------------------------------------------------------------------


def eval_pairs() -> list[tuple[str, str, dict, int, bool, bool]]:
    """(group, name, sample, iters, kitti_padding, seen_in_training)."""
    data = SHARED / "data"
    pairs = []
    for pass_name in ("clean", "final"):
        ds = datasets.MpiSintel(data / "sintel", passes=(pass_name,))
        for i, (img1, _, _) in enumerate(ds.entries):
            pairs.append(
                (
                    "sintel " + pass_name,
                    f"{img1.parent.name} {img1.stem[-1]}",
                    ds[i],
                    32,
                    False,
                    False,
                )
            )
    kitti = datasets.Kitti2015(data / "kitti15")
    for i, (img1, _, _) in enumerate(kitti.entries):
        pairs.append(("kitti15", img1.stem[:6], kitti[i], 24, True, False))
    chairs = datasets.FlyingChairs(data / "chairs")
    for i, (img1, _, _) in enumerate(chairs.entries):
        pairs.append(("chairs", img1.name[:7], chairs[i], 24, False, True))
    mb = datasets.Middlebury(data / "middlebury")
    for i, (img1, _, _) in enumerate(mb.entries):
        pairs.append(("middlebury", img1.parent.name, mb[i], 32, False, True))
    return pairs


def night_version(
    img1: torch.Tensor, img2: torch.Tensor, key: str
) -> tuple[torch.Tensor, torch.Tensor]:
    """A fixed synthetic night version of a pair: the seed comes from the pair's name."""
    seed = int.from_bytes(hashlib.sha256(key.encode()).digest()[:8], "little") >> 1
    degrader = lowlight.LowLightDegrader(lowlight.LowLightConfig.from_dict(NIGHT_EVAL))
    dark1, dark2 = degrader(img1[None], img2[None], torch.Generator().manual_seed(seed))
    return dark1[0], dark2[0]


def load_models(out: Path) -> dict[str, torch.nn.Module]:
    result = {
        "official": models.build_model({"arch": "raft_small", "init": {"authors": str(CHECKPOINT)}})
    }
    for name in ("finetune_plain", "finetune_lowlight"):
        path = out / name / "final.pt"
        if path.exists():
            result[name] = models.build_model(
                {"arch": "raft_small", "init": {"checkpoint": str(path)}}
            )
    return {k: m.eval() for k, m in result.items()}


def do_eval(out: Path) -> dict:
    torch.set_num_threads(1)
    nets = load_models(out)
    rows = []
    for group, name, sample, iters, kitti_pad, seen in eval_pairs():
        key = f"{group}/{name}"
        dark1, dark2 = night_version(sample["img1"], sample["img2"], key)
        if group == "sintel clean" and name == "alley_1 1":
            save_image(out / "night_example.png", dark1)
        for condition, (i1, i2) in (
            ("clean", (sample["img1"], sample["img2"])),
            ("night", (dark1, dark2)),
        ):
            for model_name, net in nets.items():
                flow = models.estimate(net, i1[None], i2[None], iters, bottom_only=kitti_pad)
                metrics = losses.flow_metrics(flow, sample["flow"][None], sample["valid"][None])
                rows.append(
                    {
                        "group": group,
                        "pair": name,
                        "seen": seen,
                        "condition": condition,
                        "model": model_name,
                        **metrics,
                    }
                )
                print(
                    f"{key:28s} {condition:5s} {model_name:18s} EPE {metrics['epe']:.3f}",
                    flush=True,
                )
    (out / "eval_rows.json").write_text(json.dumps(rows, indent=1))
    table = summarise(rows, list(nets))
    (out / "table.md").write_text(table)
    print(table)
    return {"rows": rows, "table": table}


def summarise(rows: list[dict], model_names: list[str]) -> str:
    groups = []
    for r in rows:
        if r["group"] not in groups:
            groups.append(r["group"])
    lines = [
        "| set (pairs) | seen in training | condition | " + " | ".join(model_names) + " |",
        "|---|---|---|" + "---|" * len(model_names),
    ]
    for held_out in (True, False):
        for condition in ("clean", "night"):
            for group in groups:
                sel = [r for r in rows if r["group"] == group and r["condition"] == condition]
                if not sel or sel[0]["seen"] == held_out:
                    continue
                count = len({r["pair"] for r in sel})
                cells = []
                for m in model_names:
                    epes = [r["epe"] for r in sel if r["model"] == m]
                    cells.append(f"{np.mean(epes):.3f}")
                lines.append(
                    f"| {group} ({count}) | {'no' if held_out else 'yes'} | {condition} | "
                    + " | ".join(cells)
                    + " |"
                )
    return (
        "\n".join(lines)
        + "\n\nMean end-point error (px) over the pairs of each set; lower is better.\n"
    )


# --- figures --------------------------------------------------------------------------


def flow_to_colour(flow: np.ndarray, max_radius: float | None = None) -> np.ndarray:
    """Middlebury colour wheel (docs/ARCHITECTURE.md §8), uint8 RGB."""
    segments = [
        (15, (255, 0, 0), (255, 255, 0)),
        (6, (255, 255, 0), (0, 255, 0)),
        (4, (0, 255, 0), (0, 255, 255)),
        (11, (0, 255, 255), (0, 0, 255)),
        (13, (0, 0, 255), (255, 0, 255)),
        (6, (255, 0, 255), (255, 0, 0)),
    ]
    wheel = []
    for count, start, end in segments:
        for i in range(count):
            t = i / count
            wheel.append([s + (e - s) * t for s, e in zip(start, end)])
    wheel = np.array(wheel, np.float32) / 255.0
    u, v = flow[..., 0], flow[..., 1]
    radius = np.sqrt(u**2 + v**2)
    max_radius = max_radius or max(float(radius.max()), 1e-6)
    r = radius / max_radius
    angle = np.arctan2(-v, -u) / np.pi
    pos = (angle + 1) / 2 * (len(wheel) - 1)
    k0 = np.floor(pos).astype(int)
    k1 = (k0 + 1) % len(wheel)
    f = (pos - k0)[..., None]
    colour = (1 - f) * wheel[k0] + f * wheel[k1]
    inside = (r <= 1)[..., None]
    colour = np.where(inside, 1 - np.minimum(r, 1)[..., None] * (1 - colour), colour * 0.75)
    return (colour * 255).astype(np.uint8)


def label_panel(panel: np.ndarray, label: str, scale: float = 0.7) -> None:
    # Dark outline first: the labels must read on white (zero-flow) panels too.
    cv2.putText(panel, label, (8, 24), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 4)
    cv2.putText(panel, label, (8, 24), cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 2)


def save_image(path: Path, img: torch.Tensor) -> None:
    rgb = (img.permute(1, 2, 0).clamp(0, 1).numpy() * 255).astype(np.uint8)
    cv2.imwrite(str(path), rgb[:, :, ::-1])


def do_figures(out: Path, width: int = 640) -> list[Path]:
    """Four panels per night pair: frame 1 | official | fine-tuned plain | fine-tuned low-light."""
    torch.set_num_threads(1)
    nets = load_models(out)
    written = []
    for folder in ("oxford", "dashcam"):
        frames = sorted((SHARED / "data" / "night" / folder).glob("*.png"))[:2]
        if len(frames) < 2:
            continue
        imgs = []
        for frame in frames:
            rgb = cv2.imread(str(frame))[:, :, ::-1]
            height = int(round(rgb.shape[0] * width / rgb.shape[1] / 8) * 8)
            imgs.append(cv2.resize(rgb, (width, height), interpolation=cv2.INTER_AREA))
        t1, t2 = (torch.from_numpy(i.astype(np.float32) / 255).permute(2, 0, 1) for i in imgs)
        flows = {
            name: models.estimate(net, t1[None], t2[None], 32)[0].permute(1, 2, 0).numpy()
            for name, net in nets.items()
        }
        shared_radius = max(float(np.linalg.norm(f, axis=2).max()) for f in flows.values())
        panels = [imgs[0]] + [flow_to_colour(f, shared_radius) for f in flows.values()]
        labels = ["frame " + frames[0].stem] + list(flows)
        for panel, label in zip(panels, labels):
            label_panel(panel, label)
        grid = np.concatenate(
            [
                np.concatenate(panels[:2], 1),
                np.concatenate(
                    panels[2:4] if len(panels) >= 4 else panels[2:] + [np.zeros_like(imgs[0])], 1
                ),
            ],
            0,
        )
        path = out / f"night_{folder}.png"
        cv2.imwrite(str(path), grid[:, :, ::-1])
        stats = {
            name: {
                "mean_magnitude": float(np.linalg.norm(f, axis=2).mean()),
                "p99_magnitude": float(np.percentile(np.linalg.norm(f, axis=2), 99)),
            }
            for name, f in flows.items()
        }
        (out / f"night_{folder}.json").write_text(json.dumps(stats, indent=1))
        print(path, stats)
        written.append(path)
    return written


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="python3 -m training.experiments.raft_dark",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("stage", choices=["train", "eval", "figures", "all"])
    parser.add_argument(
        "--out", default="/tmp/vkflow_raft_dark", help="output folder, outside the repository"
    )
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--resume", action="store_true")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    if not CHECKPOINT.exists():
        print(f"raft_dark: the official checkpoint {CHECKPOINT} is missing")
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.stage in ("train", "all"):
        do_train(out, args.steps, args.seed, args.resume)
    if args.stage in ("eval", "all"):
        do_eval(out)
    if args.stage in ("figures", "all"):
        do_figures(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
