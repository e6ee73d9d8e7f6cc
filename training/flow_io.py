"""Flow file formats (docs/ARCHITECTURE.md §8): Middlebury .flo, KITTI 16-bit PNG, PFM."""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np

FLO_MAGIC = 202021.25
# Middlebury marks unknown flow with huge values; anything above this is invalid.
FLO_UNKNOWN = 1e9


def read_flo(path: str | Path) -> np.ndarray:
    """Returns an H×W×2 float32 array (u right, v down)."""
    with open(path, "rb") as f:
        magic = np.fromfile(f, np.float32, count=1)
        if magic.size != 1 or magic[0] != FLO_MAGIC:
            raise ValueError(f"{path}: not a .flo file (bad magic)")
        width, height = np.fromfile(f, np.int32, count=2)
        data = np.fromfile(f, np.float32, count=int(width) * int(height) * 2)
    if data.size != width * height * 2:
        raise ValueError(f"{path}: truncated .flo file")
    return data.reshape(int(height), int(width), 2)


def write_flo(path: str | Path, flow: np.ndarray) -> None:
    flow = np.asarray(flow, np.float32)
    if flow.ndim != 3 or flow.shape[2] != 2:
        raise ValueError("flow must be H×W×2")
    with open(path, "wb") as f:
        np.array([FLO_MAGIC], np.float32).tofile(f)
        np.array([flow.shape[1], flow.shape[0]], np.int32).tofile(f)
        flow.tofile(f)


def flo_valid(flow: np.ndarray) -> np.ndarray:
    """Valid mask of a dense .flo flow: finite and not marked unknown."""
    return np.isfinite(flow).all(axis=2) & (np.abs(flow) < FLO_UNKNOWN).all(axis=2)


def read_kitti_png(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """KITTI flow PNG: returns (H×W×2 float32 flow, H×W bool valid)."""
    raw = cv2.imread(str(path), cv2.IMREAD_ANYDEPTH | cv2.IMREAD_COLOR)
    if raw is None or raw.dtype != np.uint16:
        raise ValueError(f"{path}: not a 16-bit KITTI flow PNG")
    raw = raw[:, :, ::-1].astype(np.float32)  # OpenCV reads BGR
    flow = (raw[:, :, :2] - 2.0**15) / 64.0
    valid = raw[:, :, 2] > 0
    return flow, valid


def write_kitti_png(path: str | Path, flow: np.ndarray, valid: np.ndarray | None = None) -> None:
    if valid is None:
        valid = np.ones(flow.shape[:2], bool)
    encoded = np.clip(
        np.round(np.asarray(flow, np.float64) * 64.0 + 2.0**15), 0, 2**16 - 1
    ).astype(np.uint16)
    rgb = np.dstack([encoded, valid.astype(np.uint16)])
    cv2.imwrite(str(path), rgb[:, :, ::-1])


def read_pfm(path: str | Path) -> np.ndarray:
    """PFM image, rows returned top to bottom; H×W×C (C = 1 or 3) float32."""
    with open(path, "rb") as f:
        header = f.readline().strip()
        if header not in (b"PF", b"Pf"):
            raise ValueError(f"{path}: not a PFM file")
        channels = 3 if header == b"PF" else 1
        dims = re.match(rb"^(\d+)\s+(\d+)\s*$", f.readline())
        if dims is None:
            raise ValueError(f"{path}: bad PFM size line")
        width, height = int(dims.group(1)), int(dims.group(2))
        scale = float(f.readline().strip())
        dtype = "<f4" if scale < 0 else ">f4"
        data = np.fromfile(f, dtype, count=width * height * channels)
    if data.size != width * height * channels:
        raise ValueError(f"{path}: truncated PFM file")
    return np.flipud(data.reshape(height, width, channels)).astype(np.float32)


def write_pfm(path: str | Path, data: np.ndarray) -> None:
    data = np.asarray(data, np.float32)
    if data.ndim == 2:
        data = data[:, :, None]
    header = b"PF\n" if data.shape[2] == 3 else b"Pf\n"
    with open(path, "wb") as f:
        f.write(header)
        f.write(f"{data.shape[1]} {data.shape[0]}\n-1\n".encode())
        np.flipud(data).astype("<f4").tofile(f)


def read_pfm_flow(path: str | Path) -> np.ndarray:
    """FlyingThings3D stores flow as 3-channel PFM with an unused third channel."""
    return read_pfm(path)[:, :, :2]


def read_image(path: str | Path) -> np.ndarray:
    """RGB uint8 H×W×3 (grey images are expanded, alpha dropped)."""
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise ValueError(f"{path}: cannot read image")
    return img[:, :, ::-1].copy()
