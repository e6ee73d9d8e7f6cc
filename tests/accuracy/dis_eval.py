"""OpenCV's DIS optical flow (medium preset) on the datasets `vkflow eval` reads, averaged the
same way, as the classical baseline next to the learned models (``--zero``: the zero-flow
baseline instead, the EPE of doing nothing).

    /usr/bin/python3 tests/accuracy/dis_eval.py --dataset NAME ROOT [--dataset NAME ROOT ...]
        [--json OUT.json] [--label LABEL] [--zero]

NAME: sintel-clean, sintel-final, middlebury, chairs, kitti15 (the readers of
training/datasets.py). Sintel pools all valid pixels; KITTI averages per-image EPE and pools
Fl-all; the others average per-image EPE — as `vkflow eval` does. DIS runs on 8-bit grey
images (its only input), forward flow frame 1 → frame 2.
"""

import argparse
import json
import os
import sys
import time

import cv2
import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, REPO)

from training import datasets, losses  # noqa: E402

READERS = {
    "sintel-clean": lambda root: datasets.MpiSintel(root, passes=["clean"]),
    "sintel-final": lambda root: datasets.MpiSintel(root, passes=["final"]),
    "middlebury": datasets.Middlebury,
    "chairs": lambda root: datasets.FlyingChairs(root, split="all"),
    "kitti15": datasets.Kitti2015,
}
POOLED = {"sintel-clean", "sintel-final"}


def dis_flow(img1: np.ndarray, img2: np.ndarray) -> np.ndarray:
    dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
    grey1, grey2 = (cv2.cvtColor(img, cv2.COLOR_RGB2GRAY) for img in (img1, img2))
    return dis.calc(grey1, grey2, None)


def evaluate(name: str, root: str, method=None) -> dict:
    method = method or dis_flow
    ds = READERS[name](root)
    per_sample = []
    for index in range(len(ds)):
        sample = ds.load(index)
        start = time.time()
        flow = method(sample["img1"], sample["img2"])
        seconds = time.time() - start
        metrics = losses.flow_metrics_hw(flow, sample["flow"], sample["valid"])
        per_sample.append(
            {
                "index": index,
                "epe": metrics["epe"],
                "fl_all": metrics["fl_all"],
                "valid_pixels": metrics["pixels"],
                "seconds": round(seconds, 3),
            }
        )
    if not per_sample:
        raise SystemExit(f"dis_eval: {name} at {root} has no samples")
    pixels = np.array([s["valid_pixels"] for s in per_sample], np.float64)

    def pooled(key):
        return float(np.dot([s[key] for s in per_sample], pixels) / pixels.sum())

    epe = pooled("epe") if name in POOLED else float(np.mean([s["epe"] for s in per_sample]))
    return {
        "dataset": name,
        "root": root,
        "epe": epe,
        "fl_all": pooled("fl_all"),
        "samples": len(per_sample),
        "per_sample": per_sample,
    }


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--dataset", nargs=2, action="append", required=True, metavar=("NAME", "ROOT")
    )
    parser.add_argument("--json")
    parser.add_argument("--label")
    parser.add_argument("--zero", action="store_true", help="evaluate zero flow instead of DIS")
    args = parser.parse_args()
    label = args.label or ("zero flow" if args.zero else "DIS medium")
    method = (
        (lambda img1, img2: np.zeros(img1.shape[:2] + (2,), np.float32)) if args.zero else dis_flow
    )
    results = []
    for name, root in args.dataset:
        if name not in READERS:
            print(
                f"dis_eval: unknown dataset {name!r}; expected one of {sorted(READERS)}",
                file=sys.stderr,
            )
            return 2
        result = evaluate(name, root, method)
        result["weights_label"] = label
        results.append(result)
        print(
            f"{label}  {name:13s} EPE {result['epe']:.3f}  "
            f"Fl-all {100 * result['fl_all']:.2f} %  ({result['samples']} pairs)"
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"results": results}, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
