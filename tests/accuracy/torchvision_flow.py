"""torchvision 0.14's RAFT on one image pair, padded like vkflow (the independent reference).

    /usr/bin/python3 tests/accuracy/torchvision_flow.py WEIGHTS IMG1 IMG2 OUT.flo
        [--iters N] [--kitti] [--threads T]

WEIGHTS is a vkflow .safetensors file (weights/convert.py). The pair is padded to a multiple
of 8 by edge replication (centred; --kitti: all rows at the bottom), normalised 2*(x/255)-1,
run for N iterations, and the full-resolution flow cropped back and written as Middlebury .flo.
Prints the wall time of the forward pass.
"""

import argparse
import os
import sys
import time

import cv2
import numpy as np
import torch
import torch.nn.functional as F

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, REPO)

from weights.convert import load_into_torchvision, read_safetensors  # noqa: E402


def padding(height, width, kitti):
    pad_h, pad_w = (8 - height % 8) % 8, (8 - width % 8) % 8
    left, right = pad_w // 2, pad_w - pad_w // 2
    if kitti:
        return 0, pad_h, left, right
    return pad_h // 2, pad_h - pad_h // 2, left, right


def load_rgb(path):
    bgr = cv2.imread(path, cv2.IMREAD_COLOR)
    if bgr is None:
        raise SystemExit(f"cannot read image {path}")
    return torch.from_numpy(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)).permute(2, 0, 1).float()[None]


def write_flo(path, flow_hw2):
    h, w = flow_hw2.shape[:2]
    with open(path, "wb") as f:
        np.array([202021.25], np.float32).tofile(f)
        np.array([w, h], np.int32).tofile(f)
        flow_hw2.astype(np.float32).tofile(f)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("weights")
    p.add_argument("image1")
    p.add_argument("image2")
    p.add_argument("output")
    p.add_argument("--iters", type=int, default=12)
    p.add_argument("--kitti", action="store_true")
    p.add_argument("--threads", type=int, default=1)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    tensors, _ = read_safetensors(a.weights)
    model = load_into_torchvision(
        {k: torch.from_numpy(np.asarray(v, np.float32)) for k, v in tensors.items()}
    ).eval()
    i1, i2 = load_rgb(a.image1), load_rgb(a.image2)
    h, w = i1.shape[-2:]
    top, bottom, left, right = padding(h, w, a.kitti)
    pad = lambda x: F.pad(x, [left, right, top, bottom], mode="replicate")  # noqa: E731
    i1, i2 = pad(2 * (i1 / 255.0) - 1.0), pad(2 * (i2 / 255.0) - 1.0)
    with torch.no_grad():
        start = time.perf_counter()
        flow = model(i1, i2, num_flow_updates=a.iters)[-1]
        elapsed = time.perf_counter() - start
    flow = flow[0, :, top : top + h, left : left + w].permute(1, 2, 0).numpy()
    write_flo(a.output, flow)
    print(
        f"torchvision forward: {elapsed * 1000:.1f} ms ({a.iters} iterations, {a.threads} threads)"
    )


if __name__ == "__main__":
    main()
