"""torchvision 0.14's RAFT on the CPU, timed like vkflow_raft_bench (the comparison baseline).

    /usr/bin/python3 benchmarks/torchvision_bench.py WEIGHTS PAIR_DIR [--iters 12]
        [--repeats 2] [--threads T] [--device cpu|cuda] [--fp16]

WEIGHTS is a vkflow .safetensors file (weights/convert.py), loaded into torchvision's model;
PAIR_DIR holds image1.png and image2.png as written by `vkflow_raft_bench --save-pair DIR`, so
both sides see the same input. The pair is padded to a multiple of 8 (centred edge
replication, as vkflow does) and normalised 2*(x/255)-1 before timing; the timed part is the
forward pass under torch.no_grad() in eval mode. One warm-up run, then N timed runs.
T defaults to torch's own default (all cores). --device cuda runs it on the GPU (eager
PyTorch, synchronised around each timed run); --fp16 runs the model in half precision there
(autocast to float16, as PyTorch users would). The last line of stdout is one JSON object.
"""

import argparse
import contextlib
import json
import os
import statistics
import sys
import time

import cv2
import numpy as np
import torch
import torch.nn.functional as F

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

from weights.convert import load_into_torchvision, read_safetensors  # noqa: E402


def load_rgb(path):
    bgr = cv2.imread(path, cv2.IMREAD_COLOR)
    if bgr is None:
        raise SystemExit(f"cannot read image {path}")
    return torch.from_numpy(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)).permute(2, 0, 1).float()[None]


def to_input(image):
    h, w = image.shape[-2:]
    pad_h, pad_w = -h % 8, -w % 8
    top, left = pad_h // 2, pad_w // 2
    padded = F.pad(image, [left, pad_w - left, top, pad_h - top], mode="replicate")
    return 2 * (padded / 255.0) - 1.0, (top, left, h, w)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("weights")
    p.add_argument("pair_dir")
    p.add_argument("--iters", type=int, default=12)
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--threads", type=int, default=0, help="0: torch's default (all cores)")
    p.add_argument("--device", default="cpu", choices=("cpu", "cuda"))
    p.add_argument("--fp16", action="store_true", help="autocast to float16 (CUDA only)")
    a = p.parse_args()
    if a.device == "cuda" and not torch.cuda.is_available():
        raise SystemExit("torchvision_bench.py: --device cuda, but torch sees no CUDA device")
    if a.fp16 and a.device != "cuda":
        raise SystemExit(
            "torchvision_bench.py: --fp16 needs --device cuda (no fp16 RAFT on the CPU)"
        )
    if a.threads > 0:
        torch.set_num_threads(a.threads)
    threads = torch.get_num_threads()

    tensors, metadata = read_safetensors(a.weights)
    model = load_into_torchvision({k: np.asarray(v, np.float32) for k, v in tensors.items()})
    model.eval().to(a.device)
    arch = metadata.get("arch", "?")
    image1, crop = to_input(load_rgb(os.path.join(a.pair_dir, "image1.png")))
    image2, _ = to_input(load_rgb(os.path.join(a.pair_dir, "image2.png")))
    image1, image2 = image1.to(a.device), image2.to(a.device)
    sync = torch.cuda.synchronize if a.device == "cuda" else (lambda: None)
    precision = "fp16" if a.fp16 else "fp32"
    top, left, h, w = crop
    print(
        f"torchvision {torch.__version__} RAFT-{arch}, {w}x{h}, {a.iters} iterations, "
        f"{threads} threads, {a.device} {precision}, {a.repeats} timed runs",
        flush=True,
    )

    wall_ms = []
    autocast = torch.autocast("cuda", dtype=torch.float16) if a.fp16 else contextlib.nullcontext()
    with torch.no_grad(), autocast:
        for run in range(a.repeats + 1):
            sync()
            start = time.perf_counter()
            flow = model(image1, image2, num_flow_updates=a.iters)[-1]
            sync()
            elapsed = (time.perf_counter() - start) * 1000.0
            label = "warm-up" if run == 0 else f"run {run}"
            print(f"{label}: {elapsed:.1f} ms", flush=True)
            if run > 0:
                wall_ms.append(elapsed)
    flow = flow[0, :, top : top + h, left : left + w].float().cpu()
    mean_flow = [float(flow[0].mean()), float(flow[1].mean())]
    median = statistics.median(wall_ms)
    print(f"median: {median:.1f} ms per frame ({threads} threads)")
    print(
        json.dumps(
            {
                "bench": "torchvision",
                "model": f"raft_{arch}",
                "torch": torch.__version__,
                "threads": threads,
                "device": a.device,
                "precision": precision,
                "height": h,
                "width": w,
                "iterations": a.iters,
                "repeats": a.repeats,
                "wall_ms": median,
                "runs_ms": wall_ms,
                "mean_flow": mean_flow,
            }
        )
    )


if __name__ == "__main__":
    main()
