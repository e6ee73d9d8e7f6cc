"""vkflow.golden: record a model's outputs on fixed inputs, then check another device against
the recording. The same recordings as ``vkflow golden record`` / ``vkflow golden check``, made
and checked by the same code (the io library's vkflow/io/golden.hpp): a folder with
manifest.json ("vkflow-golden-1"), the inputs as PNG, the 1/8-resolution and full-resolution
flows as .flo and a copy of the weights, so either tool checks what the other recorded.

    vkflow.golden.record("rec", weights="raft-small.safetensors", iters=12)
    report = vkflow.golden.check("rec")            # on this machine's device
    assert report["passed"], report["outputs"]

Failures raise vkflow.Error (kIo: not a recording; kFormat: a malformed manifest, a path
leaving the folder, sizes that disagree, weights other than the recorded ones).
"""

import os

import numpy as np

from . import _vkflow
from ._error import Error

__all__ = ["DEFAULT_TOLERANCE", "check", "record"]

#: The check's default bound on the per-pixel end-point difference, in pixels.
DEFAULT_TOLERANCE = _vkflow.golden.default_tolerance

_CORRELATION = ("auto", "volume", "onthefly")
_PADDING = {"centered": _vkflow.PaddingMode.centered, "kitti": _vkflow.PaddingMode.kitti}


def _invalid(message):
    return Error(_vkflow.ErrorCode.kInvalidArgument, message, _vkflow.ErrorHint.kNone)


def _rgb(image):
    if isinstance(image, (str, os.PathLike)):
        return _vkflow.io.read_image(str(image))
    return np.ascontiguousarray(image, dtype=np.uint8)


def _inputs(inputs):
    """(name, H x W x 3 uint8 RGB, same) triples from (name, img1, img2) or (path1, path2)."""
    if inputs is None:
        return None
    cases = []
    for item in inputs:
        if len(item) == 2 and all(isinstance(p, (str, os.PathLike)) for p in item):
            cases.append((os.path.basename(str(item[0])), _rgb(item[0]), _rgb(item[1])))
        elif len(item) == 3:
            cases.append((str(item[0]), _rgb(item[1]), _rgb(item[2])))
        else:
            raise _invalid("each input is (path1, path2) or (name, img1, img2)")
    if not cases:
        raise _invalid("inputs is empty; None records the two synthetic pairs")
    return cases


def record(
    directory,
    weights=None,
    inputs=None,
    iters=12,
    correlation="auto",
    padding="centered",
    device=None,
    validation=False,
):
    """Records the outputs of the model in ``weights`` (None: the default model) into
    ``directory`` (created if missing), as ``vkflow golden record`` does.

    inputs: None for the tool's two synthetic pairs (160x128 and 197x130), or a list of
        (path1, path2) image files (named after the first) or (name, img1, img2) with
        H x W x 3 uint8 RGB arrays.
    iters, correlation ("auto", "volume", "onthefly"), padding ("centered", "kitti"): the
        estimate's options, stored in the manifest for the check.
    Returns one {case, output, width, height} per recorded flow.
    """
    if correlation not in _CORRELATION:
        raise _invalid(f"correlation must be one of {', '.join(_CORRELATION)}, got {correlation!r}")
    if padding not in _PADDING:
        raise _invalid(f"padding must be one of {', '.join(_PADDING)}, got {padding!r}")
    options = _vkflow.EstimateOptions()
    options.iterations = int(iters)
    options.correlation = getattr(_vkflow.CorrelationMode, correlation)
    options.padding = _PADDING[padding]
    path = _vkflow.default_weights_path() if weights is None else weights
    return _vkflow.golden.record(
        str(directory),
        str(path),
        "" if device is None else str(device),
        bool(validation),
        _inputs(inputs),
        options,
    )


def check(directory, tolerance=DEFAULT_TOLERANCE, device=None, validation=False):
    """Checks this device against the recording in ``directory``, as ``vkflow golden check``.

    Every case is read and verified before the device is opened. Returns {recorded_on, device,
    tolerance, outputs, passed}: one output per flow, {case, output, width, height,
    recorded_width, recorded_height, max_difference, mean_difference (end-point, px), ok}.
    """
    if not tolerance >= 0:
        raise _invalid(f"tolerance must be at least 0, got {tolerance!r}")
    return _vkflow.golden.check(
        str(directory), float(tolerance), "" if device is None else str(device), bool(validation)
    )
