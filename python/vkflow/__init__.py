"""vkflow: RAFT optical flow on Vulkan, from Python.

    import vkflow
    engine = vkflow.Engine("raft-small.safetensors")   # or Engine() for the default model
    session = engine.session()                          # one per stream (warm start, buffers)
    flow = session.flow(img1, img2, iters=12)           # H x W x 2 float32, (u, v) in pixels

A thin layer over the C++ API (include/vkflow/vkflow.hpp): the engine computes exactly what
``vkflow flow`` computes for the same 8-bit pixels. Failures raise ``vkflow.Error``.
"""

import numpy as np

from . import _vkflow, golden, io
from ._error import Error
from ._vkflow import ErrorCode, ErrorHint

__all__ = [
    "Engine",
    "Error",
    "ErrorCode",
    "ErrorHint",
    "Session",
    "default_weights_path",
    "golden",
    "io",
    "list_devices",
]
__version__ = _vkflow.version()

#: The smallest width and height the engine accepts (RAFT's pyramid needs it).
MIN_IMAGE_SIDE = _vkflow.min_image_side

_PIXEL = _vkflow.PixelFormat
# (dtype, three channels?, channels) -> the core's format: the bytes go to the device as they are.
_FORMATS = {
    (np.uint8, True, "rgb"): _PIXEL.rgb,
    (np.uint8, True, "bgr"): _PIXEL.bgr,
    (np.uint8, False, "rgb"): _PIXEL.gray,
    (np.uint8, False, "bgr"): _PIXEL.gray,
    (np.uint16, True, "rgb"): _PIXEL.rgb16,
    (np.uint16, True, "bgr"): _PIXEL.bgr16,
    (np.uint16, False, "rgb"): _PIXEL.gray16,
    (np.uint16, False, "bgr"): _PIXEL.gray16,
}
_CHANNELS = ("rgb", "bgr")
_LAYOUTS = (None, "nv12")
_CORRELATION = {m: getattr(_vkflow.CorrelationMode, m) for m in ("auto", "volume", "onthefly")}
_PADDING = {"centered": _vkflow.PaddingMode.centered, "kitti": _vkflow.PaddingMode.kitti}
_RESOLUTION = {"full": _vkflow.OutputResolution.full, "low": _vkflow.OutputResolution.low}
_ARCHITECTURE = {"small": _vkflow.Architecture.small, "large": _vkflow.Architecture.large}
_PRECISIONS = {p: getattr(_vkflow.Precision, p) for p in ("fp32", "fp16")}


def _invalid(message):
    return Error(ErrorCode.kInvalidArgument, message, ErrorHint.kNone)


def _choice(name, value, table):
    if value not in table:
        raise _invalid(f"{name} must be one of {', '.join(map(repr, table))}, got {value!r}")
    return table[value]


def _packed(array):
    """The array itself when its pixels are packed (rows may be padded, as in a crop of a larger
    array, which is then passed without a copy); a packed copy otherwise."""
    item = array.itemsize
    pixel = item * (array.shape[2] if array.ndim == 3 else 1)
    inner = (pixel, item) if array.ndim == 3 else (pixel,)
    rows_ok = array.strides[0] >= pixel * array.shape[1]
    return array if array.strides[1:] == inner and rows_ok else np.ascontiguousarray(array)


def _as_image(array, name, float_scale, channels, layout):
    """(array, the core's PixelFormat) for one input image.

    uint8 and uint16 arrays go to the engine as they are, in the matching format (H x W x 3 as
    RGB or BGR, H x W or H x W x 1 as gray; 16-bit values map to 8 bits as v / 257 on the
    device); layout "nv12" takes a (H + H/2) x W uint8 array. Float input is quantised to 8 bits
    (round to nearest) here: the core takes integer pixels.
    """
    array = np.asarray(array)
    if layout == "nv12":
        if array.dtype != np.uint8 or array.ndim != 2:
            raise _invalid(
                f"{name} in nv12 layout must be a (H + H/2) x W uint8 array (the Y rows, then "
                f"the interleaved U, V rows), got {array.dtype} of shape {array.shape}"
            )
        return _packed(array), _PIXEL.nv12
    if array.ndim == 3 and array.shape[2] == 1:
        array = array[:, :, 0]
    if array.ndim not in (2, 3) or (array.ndim == 3 and array.shape[2] != 3):
        raise _invalid(
            f"{name} must be H x W x 3 (colour) or H x W (grayscale), got shape {array.shape}"
        )
    if array.dtype.kind == "u" and array.itemsize == 2 and not array.dtype.isnative:
        array = array.astype(np.uint16)  # the core reads native-endian values
    if array.dtype in (np.float32, np.float64):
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
        array = np.rint(array * (255.0 / float_scale)).astype(np.uint8)
    elif array.dtype not in (np.uint8, np.uint16):
        raise _invalid(f"{name} must be uint8, uint16, float32 or float64, got {array.dtype}")
    return _packed(array), _FORMATS[(array.dtype.type, array.ndim == 3, channels)]


def _as_pair(img1, img2, float_scale, channels, layout):
    """Both images in one format (the core takes any two, but a pair of two kinds is almost
    always a mistake, so it is refused)."""
    _choice("channels", channels, {c: c for c in _CHANNELS})
    _choice("layout", layout, {v: v for v in _LAYOUTS})
    a, format_a = _as_image(img1, "img1", float_scale, channels, layout)
    b, format_b = _as_image(img2, "img2", float_scale, channels, layout)
    if format_a != format_b:
        raise _invalid(f"img1 is {format_a.name} but img2 is {format_b.name}: give one kind")
    return a, b, format_a


class Engine:
    """One model's weights on one Vulkan device, shared by any number of sessions.

    weights: a vkflow .safetensors file (weights/convert.py writes them); None = the default
        model ($VKFLOW_WEIGHTS, else the copy installed with the library or in the source tree).
    device: None = automatic (discrete GPU first); a device index or a UUID string.
    precision: "fp32" or "fp16" (the correlation volume and the encoders' activations kept as
        16-bit floats, about a third less device memory; arithmetic stays fp32; kUnsupported on
        a device without 16-bit storage).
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
        chosen_precision = _choice("precision", precision, _PRECISIONS)
        _choice("correlation", correlation, _CORRELATION)
        self.correlation = correlation
        expected = None if model is None else _choice("model", model, _ARCHITECTURE)
        self._engine = _vkflow.Engine(
            None if weights is None else str(weights),
            "" if device is None else str(device),
            bool(validation),
            int(device_memory_budget),
            expected,
            chosen_precision,
        )

    @property
    def architecture(self):
        """ "small" or "large"."""
        return self._engine.architecture.name

    @property
    def precision(self):
        """ "fp32" or "fp16"."""
        return self._engine.precision.name

    @property
    def device(self):
        """The device: index, name, uuid, is_cpu, memory sizes, summary."""
        return self._engine.device

    def weights_metadata(self, key):
        """A metadata entry of the weights file (e.g. "source"); "" if absent."""
        return self._engine.weights_metadata(key)

    def memory_stats(self):
        """Device memory over the model and every session: {reserved_bytes (blocks allocated
        from the driver; never shrinks), live_bytes (used by buffers now), peak_live_bytes,
        allocations}."""
        return self._engine.memory_stats()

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

    def _options(self, iters, warm_start, correlation, padding, resolution):
        options = _vkflow.EstimateOptions()
        if isinstance(iters, bool) or not isinstance(iters, (int, np.integer)):
            raise _invalid(f"iters must be an integer, got {iters!r}")
        options.iterations = int(iters)
        options.warm_start = bool(warm_start)
        mode = self.engine.correlation if correlation is None else correlation
        options.correlation = _choice("correlation", mode, _CORRELATION)
        options.padding = _choice("padding", padding, _PADDING)
        options.resolution = _choice("resolution", resolution, _RESOLUTION)
        return options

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
        layout=None,
    ):
        """The optical flow from img1 to img2: H x W x 2 float32, u right, v down, in pixels.

        img1, img2: numpy arrays of the same size and kind, each side >= MIN_IMAGE_SIDE, passed
            to the engine's input formats as they are:
            uint8 H x W x 3 (channel order given by ``channels``, "rgb" or "bgr"),
            uint8 H x W (or H x W x 1) grayscale,
            uint16 of either shape (16-bit; v maps to v / 257 of the 8-bit range, so n * 257
            gives exactly the flow of the 8-bit n),
            with layout="nv12": a (H + H/2) x W uint8 array, the Y rows then the interleaved
            U, V rows (BT.601 limited range; even width and height),
            or float32 / float64 of either shape with values in [0, float_scale]
            (float_scale 1.0 or 255.0; quantised to 8 bits here, the core's input).
        iters: refinement iterations (1..1000). warm_start: start from the previous call's
            flow (RAFT's video warm start). correlation: None = the engine's default.
        padding: "centered" or "kitti" (all padding rows at the bottom).
        resolution: "full", or "low" for the 1/8-resolution flow of the padded input.
        timings: also return {stage label: GPU milliseconds} of this call, in stage order.
        """
        options = self._options(iters, warm_start, correlation, padding, resolution)
        a, b, format_ = _as_pair(img1, img2, float_scale, channels, layout)
        flow = self._session.estimate(a, b, format_, options)
        if timings:
            return flow, self.last_timings()
        return flow

    def bidirectional(
        self,
        img1,
        img2,
        iters=12,
        alpha=0.01,
        beta=0.5,
        warm_start=False,
        timings=False,
        channels="rgb",
        correlation=None,
        padding="centered",
        resolution="full",
        float_scale=1.0,
        layout=None,
    ):
        """Forward and backward flow of one pair in one submission, and where they agree:
        (forward, backward, consistent).

        forward (img1 to img2) and backward (img2 to img1) are as flow() returns.
        consistent: H x W bool, True where
        |f + b(p + f)|^2 < alpha (|f|^2 + |b(p + f)|^2) + beta (b sampled bilinearly at
        p + f(p)), False where not (occluded or mismatched) and where p + f(p) leaves the
        image; None at resolution="low". The default alpha and beta flag wrong flow too;
        alpha=0.5, beta=4 make it an occlusion mask. warm_start: each direction starts from its own
        previous flow, the backward one only when the previous call was bidirectional too
        (from a cold start the backward flow is bitwise flow(img2, img1)). Images and other
        arguments as for flow(); timings: also return the stages of both directions.
        """
        options = self._options(iters, warm_start, correlation, padding, resolution)
        a, b, format_ = _as_pair(img1, img2, float_scale, channels, layout)
        result = self._session.estimate_bidirectional(
            a, b, format_, options, float(alpha), float(beta)
        )
        if timings:
            return result + (self.last_timings(),)
        return result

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
