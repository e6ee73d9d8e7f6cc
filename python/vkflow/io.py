"""vkflow.io: flow files, colour coding and metrics, from the io library (libvkflow_io).

Flows are H x W x 2 float32 arrays (u right, v down); ``valid`` masks are H x W bool arrays
(None = every pixel valid). Readers return ``(flow, valid)``. Formats: Middlebury .flo,
KITTI 16-bit PNG, PFM; ``read_flow`` / ``write_flow`` pick by extension (.flo, .png, .pfm).
Failures raise vkflow.Error (kIo for an unreadable file, kFormat for a malformed one).
"""

import numpy as np

from . import _vkflow

_io = _vkflow.io

__all__ = [
    "epe",
    "evaluate_flow",
    "flow_to_color",
    "max_flow_radius",
    "read_flo",
    "read_flow",
    "read_image",
    "read_kitti_png",
    "read_pfm",
    "write_flo",
    "write_flow",
    "write_kitti_png",
    "write_pfm",
    "write_png",
]


def _flow(flow):
    return np.ascontiguousarray(flow, dtype=np.float32)


def _valid(valid):
    return None if valid is None else np.ascontiguousarray(valid, dtype=np.uint8)


def read_flo(path):
    """A Middlebury .flo file: (flow, valid); |x| > 1e9 marks unknown pixels."""
    return _io.read_flo(str(path))


def read_pfm(path):
    """A PFM flow file: (flow, valid); non-finite values mark invalid pixels."""
    return _io.read_pfm(str(path))


def read_kitti_png(path):
    """A KITTI 16-bit flow PNG: (flow, valid), valid from the blue channel."""
    return _io.read_kitti_png(str(path))


def read_flow(path):
    """Any flow file by extension: .flo, .png (KITTI) or .pfm."""
    return _io.read_flow(str(path))


def write_flo(path, flow, valid=None):
    """Middlebury .flo; invalid pixels are written as 1e10."""
    _io.write_flo(str(path), _flow(flow), _valid(valid))


def write_pfm(path, flow, valid=None):
    """PFM (three channels, the third 0); invalid pixels as NaN."""
    _io.write_pfm(str(path), _flow(flow), _valid(valid))


def write_kitti_png(path, flow, valid=None):
    """KITTI 16-bit PNG: rounded to 1/64 px, clamped to +-512 px."""
    _io.write_kitti_png(str(path), _flow(flow), _valid(valid))


def write_flow(path, flow, valid=None):
    """By extension: .flo, .png (KITTI) or .pfm."""
    _io.write_flow(str(path), _flow(flow), _valid(valid))


def read_image(path):
    """An image file as H x W x 3 uint8 RGB (the reader `vkflow flow` uses)."""
    return _io.read_image(str(path))


def write_png(path, image):
    """An H x W x 3 uint8 RGB array as PNG."""
    _io.write_png(str(path), np.ascontiguousarray(image, dtype=np.uint8))


def flow_to_color(flow, valid=None, max_radius=None):
    """The Middlebury colour coding as H x W x 3 uint8 RGB (invalid pixels black).

    max_radius: the |flow| that maps to full saturation; None = the largest valid |flow|.
    """
    return _io.flow_to_color(_flow(flow), _valid(valid), max_radius)


def max_flow_radius(flow, valid=None):
    """The largest |flow| over valid, finite pixels (0 when there are none)."""
    return _io.max_flow_radius(_flow(flow), _valid(valid))


def evaluate_flow(estimate, ground_truth, valid=None):
    """Metrics over the pixels valid in the ground truth: {epe, px1, px3, px5, fl_all,
    valid_pixels} (px*: fraction with EPE < n px; fl_all: KITTI's outlier fraction)."""
    return _io.evaluate_flow(_flow(estimate), _flow(ground_truth), _valid(valid))


def epe(estimate, ground_truth, valid=None):
    """The mean end-point error over the pixels valid in the ground truth."""
    return evaluate_flow(estimate, ground_truth, valid)["epe"]
