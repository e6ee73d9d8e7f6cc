"""vkflow: RAFT optical flow on Vulkan, from Python.

    import vkflow
    engine = vkflow.Engine("raft-small.safetensors")   # or Engine() for the default model
    session = engine.session()                          # one per stream (warm start, buffers)
    flow = session.flow(img1, img2, iters=12)           # H x W x 2 float32, (u, v) in pixels

A thin layer over the C++ API (include/vkflow/vkflow.hpp): the engine computes exactly what
``vkflow flow`` computes for the same 8-bit pixels. Failures raise ``vkflow.Error``.
"""

import numpy as np

from . import _vkflow, io
from ._error import Error
from ._vkflow import ErrorCode, ErrorHint

__all__ = [
    "Engine",
    "Error",
    "ErrorCode",
    "ErrorHint",
    "Session",
    "default_weights_path",
    "io",
    "list_devices",
]
__version__ = _vkflow.version()

#: The smallest width and height the engine accepts (RAFT's pyramid needs it).
MIN_IMAGE_SIDE = _vkflow.min_image_side

_CHANNELS = {"rgb": _vkflow.PixelFormat.rgb, "bgr": _vkflow.PixelFormat.bgr}
_CORRELATION = {m: getattr(_vkflow.CorrelationMode, m) for m in ("auto", "volume", "onthefly")}
_PADDING = {"centered": _vkflow.PaddingMode.centered, "kitti": _vkflow.PaddingMode.kitti}
_RESOLUTION = {"full": _vkflow.OutputResolution.full, "low": _vkflow.OutputResolution.low}
_ARCHITECTURE = {"small": _vkflow.Architecture.small, "large": _vkflow.Architecture.large}
# The core computes in float32 only; the argument exists so that code asking for another
# precision fails loudly instead of silently getting fp32.
_PRECISIONS = ("fp32",)


def _invalid(message):
    return Error(ErrorCode.kInvalidArgument, message, ErrorHint.kNone)


def _choice(name, value, table):
    if value not in table:
        raise _invalid(f"{name} must be one of {', '.join(map(repr, table))}, got {value!r}")
    return table[value]


def _as_image(array, name, float_scale):
    """An H x W x 3 uint8 array with packed pixels (no copy when the caller's is one).

    The core takes interleaved 8-bit RGB or BGR only; grayscale is replicated to three equal
    channels and float input quantised to 8 bits (round to nearest) here, in Python.
    """
    array = np.asarray(array)
    if array.ndim == 3 and array.shape[2] == 1:
        array = array[:, :, 0]
    if array.ndim not in (2, 3) or (array.ndim == 3 and array.shape[2] != 3):
        raise _invalid(
            f"{name} must be H x W x 3 (colour) or H x W (grayscale), got shape {array.shape}"
        )
    if array.dtype == np.uint8:
        pixels = array
    elif array.dtype in (np.float32, np.float64):
        if float_scale not in (1.0, 255.0):
            raise _invalid(f"float_scale must be 1.0 or 255.0, got {float_scale!r}")
        if not np.isfinite(array).all():
            raise _invalid(f"{name} has non-finite values")
        low, high = float(array.min()), float(array.max())
        if low < 0 or high > float_scale:
            raise _invalid(
                f"{name} has values in [{low:g}, {high:g}], outside [0, {float_scale:g}]"
                " (float_scale says which range float images use)"
            )
        pixels = np.rint(array * (255.0 / float_scale)).astype(np.uint8)
    else:
        raise _invalid(f"{name} must be uint8, float32 or float64, got {array.dtype}")
    if pixels.ndim == 2:
        pixels = np.repeat(pixels[:, :, None], 3, axis=2)
    packed_pixels = pixels.strides[1:] == (3, 1) and pixels.strides[0] >= 3 * pixels.shape[1]
    # Rows may be padded (a crop of a larger image is passed without a copy).
    return pixels if packed_pixels else np.ascontiguousarray(pixels)


class Engine:
    """One model's weights on one Vulkan device, shared by any number of sessions.

    weights: a vkflow .safetensors file (weights/convert.py writes them); None = the default
        model ($VKFLOW_WEIGHTS, else the copy installed with the library or in the source tree).
    device: None = automatic (discrete GPU first); a device index or a UUID string.
    precision: "fp32", the only precision the engine computes in (others raise kUnsupported).
    correlation: "auto" | "volume" | "onthefly", the default of this engine's sessions.
    model: "small" | "large" to refuse weights of the other architecture; None accepts both.
    """

    def __init__(
        self,
        weights=None,
        device=None,
        precision="fp32",
        correlation="auto",
        model=None,
        validation=False,
        device_memory_budget=0,
    ):
        if precision not in _PRECISIONS:
            raise Error(
                ErrorCode.kUnsupported,
                f"precision {precision!r} is not implemented: the engine computes in "
                f"{', '.join(_PRECISIONS)}",
                ErrorHint.kNone,
            )
        _choice("correlation", correlation, _CORRELATION)
        self.correlation = correlation
        expected = None if model is None else _choice("model", model, _ARCHITECTURE)
        self._engine = _vkflow.Engine(
            None if weights is None else str(weights),
            "" if device is None else str(device),
            bool(validation),
            int(device_memory_budget),
            expected,
        )

    @property
    def architecture(self):
        """ "small" or "large"."""
        return self._engine.architecture.name

    @property
    def device(self):
        """The device: index, name, uuid, is_cpu, memory sizes, summary."""
        return self._engine.device

    def weights_metadata(self, key):
        """A metadata entry of the weights file (e.g. "source"); "" if absent."""
        return self._engine.weights_metadata(key)

    def resolve_correlation(self, width, height):
        """Which correlation mode "auto" picks for this input size on this device."""
        return self._engine.resolve_correlation(int(width), int(height)).name

    def session(self):
        """A new stream: its own device buffers and warm-start state."""
        return Session(self, self._engine.create_session())


class Session:
    """One stream of frames. Not for use by two threads at once (that raises kBusy)."""

    def __init__(self, engine, handle):
        self.engine = engine
        self._session = handle

    def flow(
        self,
        img1,
        img2,
        iters=12,
        warm_start=False,
        timings=False,
        channels="rgb",
        correlation=None,
        padding="centered",
        resolution="full",
        float_scale=1.0,
    ):
        """The optical flow from img1 to img2: H x W x 2 float32, u right, v down, in pixels.

        img1, img2: numpy arrays of the same size, each side >= MIN_IMAGE_SIDE:
            uint8 H x W x 3 (channel order given by ``channels``, "rgb" or "bgr"),
            uint8 H x W grayscale (replicated to three channels here: the core has no gray
            format), or float32 / float64 of either shape with values in [0, float_scale]
            (float_scale 1.0 or 255.0; quantised to 8 bits, the core's input).
        iters: refinement iterations (1..1000). warm_start: start from the previous call's
            flow (RAFT's video warm start). correlation: None = the engine's default.
        padding: "centered" or "kitti" (all padding rows at the bottom).
        resolution: "full", or "low" for the 1/8-resolution flow of the padded input.
        timings: also return {stage label: GPU milliseconds} of this call, in stage order.
        """
        format_ = _choice("channels", channels, _CHANNELS)
        options = _vkflow.EstimateOptions()
        if isinstance(iters, bool) or not isinstance(iters, (int, np.integer)):
            raise _invalid(f"iters must be an integer, got {iters!r}")
        options.iterations = int(iters)
        options.warm_start = bool(warm_start)
        mode = self.engine.correlation if correlation is None else correlation
        options.correlation = _choice("correlation", mode, _CORRELATION)
        options.padding = _choice("padding", padding, _PADDING)
        options.resolution = _choice("resolution", resolution, _RESOLUTION)
        a = _as_image(img1, "img1", float_scale)
        b = _as_image(img2, "img2", float_scale)
        flow = self._session.estimate(a, b, format_, options)
        if timings:
            return flow, self.last_timings()
        return flow

    def last_timings(self):
        """{stage label: GPU milliseconds} of the most recent call, in stage order."""
        return dict(self._session.last_timings())

    def reset_warm_start(self):
        """Forget the previous frame: the next warm-started call starts cold."""
        self._session.reset_warm_start()

    @property
    def stats(self):
        """Frames, device allocations, buffers created and recordings so far."""
        return self._session.stats()


def list_devices():
    """The Vulkan devices the loader reports (dicts, as Engine.device)."""
    return _vkflow.list_devices()


def default_weights_path():
    """The file Engine() loads; vkflow.Error with hint kPassWeights when there is none."""
    return _vkflow.default_weights_path()
