"""The KITTI devkit's flow metrics in numpy, independent of vkflow's readers and metrics.

usage: metrics_reference.py GT.png EST.png
Prints one "name value" line per metric (values with full double precision); metrics_test runs
it on the devkit's demo pair and compares vkflow::io::evaluate_flow with these numbers.
"""

import sys

import cv2
import numpy as np


def read_kitti_flow(path):
    """KITTI 16-bit PNG: (u, v, valid) in the R, G, B channels; u, v = (value - 2^15) / 64."""
    bgr = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if bgr is None or bgr.dtype != np.uint16 or bgr.ndim != 3:
        raise SystemExit(f"{path}: not a 16-bit RGB PNG")
    rgb = bgr[:, :, ::-1].astype(np.float64)
    flow = (rgb[:, :, :2] - 2.0**15) / 64.0
    valid = rgb[:, :, 2] > 0
    return flow, valid


def main(argv):
    if len(argv) != 3:
        raise SystemExit(__doc__)
    gt, valid = read_kitti_flow(argv[1])
    est, _ = read_kitti_flow(argv[2])
    epe = np.linalg.norm(est - gt, axis=2)[valid]
    magnitude = np.linalg.norm(gt, axis=2)[valid]
    # Fl-all: end-point error above 3 px and above 5 % of the true flow's length.
    outlier = (epe > 3.0) & (epe > 0.05 * magnitude)
    print(f"valid_pixels {int(valid.sum())}")
    print(f"epe {float(epe.mean())!r}")
    for threshold in (1, 3, 5):
        print(f"px{threshold} {float((epe < threshold).mean())!r}")
    print(f"fl_all {float(outlier.mean())!r}")


if __name__ == "__main__":
    main(sys.argv)
