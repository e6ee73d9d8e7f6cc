"""Calibrates the forward-backward check's thresholds as an occlusion detector, and scores them.

    /usr/bin/python3 scripts/consistency_thresholds.py [--weights W] [--vkflow BIN] [--work DIR]

The check marks p consistent when |f + b∘f|² < α(|f|² + |b∘f|²) + β and p + f(p) stays in the
image. Sundaram et al.'s α = 0.01, β = 0.5 px² (vkflow's default) reject every mismatch, so
the mask flags wrong flow as well as occlusions. For a mask meant to say "occluded", α and β are
chosen here on calibration scenes from the generator (a seed the tests never use), and then
scored on held-out scenes (the tests' seed) and on Sintel's occlusion masks, next to the usual
thresholds and two baselines: a mask that calls nothing occluded, and one that flags only
destinations outside the image.

Flows come from `vkflow flow --backward`; the mask is recomputed here in numpy, independently of
the engine's shader, from the two flow files. Run from the repository root after building.
"""

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from training.flow_io import read_flo  # noqa: E402

USUAL = (0.01, 0.5)
OCCLUSION = (0.5, 4.0)  # the value vkflow documents: in the flat top of the calibration grid
ALPHAS = (0.01, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0)
BETAS = (0.5, 1.0, 2.0, 4.0, 8.0, 16.0)


class Pair:
    """The check's terms for one pair, so that any (α, β) is a cheap comparison."""

    def __init__(self, forward: np.ndarray, backward: np.ndarray, occluded: np.ndarray):
        h, w = occluded.shape
        ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
        qx, qy = xs + forward[..., 0], ys + forward[..., 1]
        self.inside = (qx >= 0) & (qx <= w - 1) & (qy >= 0) & (qy <= h - 1)
        b = cv2.remap(backward, qx, qy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        self.mismatch = ((forward + b) ** 2).sum(axis=2)
        self.magnitude = (forward**2).sum(axis=2) + (b**2).sum(axis=2)
        self.occluded = occluded

    def agreement(self, alpha: float, beta: float) -> float:
        consistent = self.inside & (self.mismatch < alpha * self.magnitude + beta)
        return float((consistent == ~self.occluded).mean())

    def occlusion_recall_precision(self, alpha: float, beta: float) -> tuple[float, float]:
        flagged = ~(self.inside & (self.mismatch < alpha * self.magnitude + beta))
        hits = float((flagged & self.occluded).sum())
        return hits / max(self.occluded.sum(), 1), hits / max(flagged.sum(), 1)

    def outside_only_agreement(self) -> float:
        return float((self.inside == ~self.occluded).mean())


def mean_agreement(pairs, alpha, beta):
    return float(np.mean([p.agreement(alpha, beta) for p in pairs]))


def flows(vkflow, weights, img1, img2, stem):
    subprocess.run(
        [vkflow, "flow", str(img1), str(img2), "--weights", str(weights), "-o", f"{stem}.flo"]
        + ["--backward", f"{stem}_b.flo"],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    return read_flo(f"{stem}.flo"), read_flo(f"{stem}_b.flo")


def generated_pairs(args, work: Path, seed: int, count: int):
    scenes = work / f"scenes_{seed}"
    subprocess.run(
        [sys.executable, "-m", "training.synthetic", "--out", str(scenes), "--count", str(count)]
        + ["--seed", str(seed), "--size", "256x320"],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    pairs = []
    for i in range(count):
        name = f"{i:05d}"
        fwd, bwd = flows(
            args.vkflow,
            args.weights,
            scenes / f"{name}_img1.ppm",
            scenes / f"{name}_img2.ppm",
            work / f"{seed}_{name}",
        )
        occluded = cv2.imread(str(scenes / f"{name}_occ.png"), cv2.IMREAD_GRAYSCALE) > 127
        pairs.append(Pair(fwd, bwd, occluded))
    return pairs


def sintel_pairs(args, work: Path):
    root = Path(args.shared) / "data/sintel"
    out = {}
    for render in ("clean", "final"):
        for scene in ("alley_1", "cave_2"):
            d = root / render / scene
            fwd, bwd = flows(
                args.vkflow,
                args.weights,
                d / "frame_0002.png",
                d / "frame_0003.png",
                work / f"{render}_{scene}",
            )
            occ_png = root / "occlusions" / scene / "frame_0002.png"
            occluded = cv2.imread(str(occ_png), cv2.IMREAD_GRAYSCALE) > 127
            out[f"Sintel {render} {scene} 2->3"] = [Pair(fwd, bwd, occluded)]
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--weights", default="build/official/raft-small.safetensors")
    parser.add_argument("--vkflow", default="build/cli/vkflow")
    parser.add_argument("--shared", default=os.environ.get("VKFLOW_SHARED", "../shared"))
    parser.add_argument("--work", help="folder for scenes and flows (default: a temporary one)")
    parser.add_argument("--calibration-seed", type=int, default=11)
    parser.add_argument("--calibration-count", type=int, default=16)
    parser.add_argument("--test-seed", type=int, default=7)
    parser.add_argument("--test-count", type=int, default=8)
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        work = Path(args.work or tmp)
        work.mkdir(parents=True, exist_ok=True)
        calibration = generated_pairs(args, work, args.calibration_seed, args.calibration_count)
        grid = sorted(
            ((mean_agreement(calibration, a, b), a, b) for a in ALPHAS for b in BETAS),
            reverse=True,
        )
        print(f"calibration: {len(calibration)} generated scenes, seed {args.calibration_seed}")
        for score, a, b in grid[:6]:
            print(f"  alpha {a:<5g} beta {b:<4g} {100 * score:6.2f} %")
        usual = mean_agreement(calibration, *USUAL)
        print(f"  usual alpha {USUAL[0]:g} beta {USUAL[1]:g}: {100 * usual:.2f} %")

        sets = {
            f"{args.test_count} generated scenes, seed {args.test_seed}": generated_pairs(
                args, work, args.test_seed, args.test_count
            )
        }
        sets.update(sintel_pairs(args, work))
        columns = {
            f"usual {USUAL[0]:g}/{USUAL[1]:g}": lambda ps: mean_agreement(ps, *USUAL),
            f"occlusion {OCCLUSION[0]:g}/{OCCLUSION[1]:g}": lambda ps: mean_agreement(
                ps, *OCCLUSION
            ),
            "outside only": lambda ps: float(np.mean([p.outside_only_agreement() for p in ps])),
            "nothing occluded": lambda ps: float(np.mean([(~p.occluded).mean() for p in ps])),
        }
        for i, label in enumerate(("recall", "precision")):
            columns[f"occlusion {label}"] = lambda ps, i=i: float(
                np.mean([p.occlusion_recall_precision(*OCCLUSION)[i] for p in ps])
            )
        print("\n| pairs | " + " | ".join(columns) + " |")
        print("|---" * (len(columns) + 1) + "|")
        for name, pairs in sets.items():
            cells = " | ".join(f"{100 * f(pairs):.2f} %" for f in columns.values())
            print(f"| {name} | {cells} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
