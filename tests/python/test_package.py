"""The Python package vkflow (python/): numpy in, numpy out, errors as vkflow.Error.

Oracles: the C++ tool `vkflow flow` on the same Sintel pair (bitwise: the package must add
nothing to the C++ API's arithmetic); torchvision 0.14 (the golden fixtures' flow, and its flow
with the official checkpoint, both computed by the ctest fixtures), within the project's
full-resolution bound of 8e-4 px and 1/8-resolution bound of 1e-4 px; the io library's files
read back by the project's independent Python reader (training/flow_io.py).

ctest (python_tests) sets PYTHONPATH to the build tree's package and VKFLOW_BIN, VKFLOW_GOLDEN
and VKFLOW_OFFICIAL to the tool and the fixture folders.
"""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from training import flow_io  # noqa: E402
from weights.convert import read_safetensors  # noqa: E402

SHARED = Path(os.environ.get("VKFLOW_SHARED", REPO.parent / "shared"))
GOLDEN = Path(os.environ.get("VKFLOW_GOLDEN", REPO / "build" / "golden"))
OFFICIAL = Path(os.environ.get("VKFLOW_OFFICIAL", REPO / "build" / "official"))
ALLEY = SHARED / "data" / "sintel" / "clean" / "alley_1"
# The iteration count of the torchvision reference flow the official_weights fixture computes.
OFFICIAL_ITERS = 32


def missing(message):
    """Skip for a user without the build or the shared data; fail in CI, which has both."""
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(message)
    pytest.skip(message)


def require(path, what):
    if not Path(path).exists():
        missing(f"{what} is missing: {path}")
    return Path(path)


@pytest.fixture(scope="module")
def vkflow():
    try:
        import vkflow
    except ImportError as error:
        missing(
            f"the vkflow package is not importable ({error}); ctest puts the build's on PYTHONPATH"
        )
    return vkflow


@pytest.fixture(scope="module")
def golden_small():
    return require(GOLDEN / "raft_small_weights.safetensors", "golden fixture weights")


@pytest.fixture(scope="module")
def small_engine(vkflow, golden_small):
    return vkflow.Engine(golden_small)


def golden_case(model, size):
    tensors, metadata = read_safetensors(
        str(require(GOLDEN / f"{model}_{size}.safetensors", "fixture"))
    )
    assert metadata["iterations"] == "12"
    return tensors


def hwc(nchw):
    return np.transpose(nchw[0], (1, 2, 0))


# --- against torchvision ------------------------------------------------------------------


@pytest.mark.parametrize(
    "model,size",
    [("raft_small", "128x160"), ("raft_small", "130x197"), ("raft_large", "128x160")],
)
def test_flow_matches_torchvision_on_golden_fixtures(vkflow, model, size):
    engine = vkflow.Engine(require(GOLDEN / f"{model}_weights.safetensors", "fixture weights"))
    case = golden_case(model, size)
    session = engine.session()
    flow = session.flow(case["image1"], case["image2"], iters=12)
    assert flow.shape == case["image1"].shape[:2] + (2,) and flow.dtype == np.float32
    # The project's full-resolution bound (the C++ engine tests use the same).
    assert np.abs(flow - hwc(case["flow_up"])).max() <= 8e-4
    low = session.flow(case["image1"], case["image2"], iters=12, resolution="low")
    assert low.shape == hwc(case["flow_low"]).shape
    assert np.abs(low - hwc(case["flow_low"])).max() <= 1e-4


@pytest.fixture(scope="module")
def sintel_pair(vkflow):
    first = require(ALLEY / "frame_0002.png", "shared Sintel frame")
    second = require(ALLEY / "frame_0003.png", "shared Sintel frame")
    return first, second


@pytest.fixture(scope="module")
def official_flow(vkflow, sintel_pair):
    """The package's flow of Sintel clean alley_1 2->3 with the official RAFT-small weights."""
    weights = require(OFFICIAL / "raft-small.safetensors", "converted official weights")
    engine = vkflow.Engine(weights)
    image1, image2 = (vkflow.io.read_image(p) for p in sintel_pair)
    return engine.session().flow(image1, image2, iters=OFFICIAL_ITERS)


def test_official_flow_equals_the_cli_bitwise(official_flow, sintel_pair, tmp_path):
    binary = os.environ.get("VKFLOW_BIN", "")
    require(binary or "<VKFLOW_BIN unset>", "the vkflow tool (VKFLOW_BIN)")
    out = tmp_path / "cli.flo"
    command = [binary, "flow", *map(str, sintel_pair), "--iters", str(OFFICIAL_ITERS)]
    command += ["--weights", str(OFFICIAL / "raft-small.safetensors"), "-o", str(out)]
    subprocess.run(command, check=True, capture_output=True)
    cli = flow_io.read_flo(str(out))
    assert cli.shape == official_flow.shape == (436, 1024, 2)
    # Bit for bit: the same engine, the same pixels, nothing added in between.
    assert np.array_equal(cli.view(np.uint32), official_flow.view(np.uint32))


def test_fp16_equals_the_cli_bitwise_and_stays_near_fp32(vkflow, golden_small, tmp_path):
    binary = os.environ.get("VKFLOW_BIN", "")
    require(binary or "<VKFLOW_BIN unset>", "the vkflow tool (VKFLOW_BIN)")
    case = golden_case("raft_small", "130x197")
    engine = vkflow.Engine(golden_small, precision="fp16")
    if not engine.device["storage_16bit"]:
        pytest.skip("no 16-bit storage on this device")
    assert engine.precision == "fp16"
    flow = engine.session().flow(case["image1"], case["image2"], iters=12)
    images = []
    for i in (1, 2):
        images.append(tmp_path / f"image{i}.png")
        vkflow.io.write_png(str(images[-1]), case[f"image{i}"])
    out = tmp_path / "cli.flo"
    command = [binary, "flow", *map(str, images), "--weights", str(golden_small)]
    command += ["--precision", "fp16", "-o", str(out)]
    subprocess.run(command, check=True, capture_output=True)
    assert np.array_equal(flow_io.read_flo(str(out)).view(np.uint32), flow.view(np.uint32))
    # The C++ test's fp16 bound against torchvision (tests/api/engine_test.cpp).
    assert np.abs(flow - hwc(case["flow_up"])).max() <= 0.15


def test_device_dict_describes_the_device(small_engine):
    device = small_engine.device
    for key in (
        "type",
        "api_version",
        "max_texel_buffer_elements",
        "subgroup_size",
        "timestamps_supported",
        "storage_16bit",
        "driver_name",
        "driver_info",
    ):
        assert key in device, key
    heaps = device["memory_heaps"]
    assert heaps and all(set(h) == {"bytes", "device_local"} for h in heaps)
    assert max(h["bytes"] for h in heaps if h["device_local"]) == device["device_memory_bytes"]
    assert device["type"] in ("discrete-gpu", "integrated-gpu", "virtual-gpu", "cpu", "other")
    assert device["is_cpu"] == (device["type"] == "cpu")


def test_official_flow_matches_torchvision(vkflow, official_flow, sintel_pair):
    reference = flow_io.read_flo(
        str(require(OFFICIAL / "torchvision_sintel_clean_alley_1_2-3.flo", "torchvision flow"))
    )
    difference = np.abs(official_flow - reference)
    print(
        f"vkflow vs torchvision: mean |diff| {difference.mean():.2e} px, max {difference.max():.2e}"
    )
    # Measured on lavapipe: mean 1.0e-5 px, max 4.8e-4 px (README); bounds as the project's.
    assert difference.mean() <= 1e-4
    assert difference.max() <= 8e-4
    ground_truth, valid = vkflow.io.read_flo(SHARED / "data/sintel/flow/alley_1/frame_0002.flo")
    epe = vkflow.io.epe(official_flow, ground_truth, valid)
    print(f"EPE against the Sintel ground truth: {epe:.4f}")
    assert abs(epe - 0.274) <= 0.01


# --- input formats ------------------------------------------------------------------------


def test_bgr_and_float_inputs_give_the_rgb_flow(small_engine):
    case = golden_case("raft_small", "130x197")
    image1, image2 = case["image1"], case["image2"]
    session = small_engine.session()
    rgb = session.flow(image1, image2, iters=2)
    # A reversed-channel view (negative stride) read as BGR is the same picture.
    bgr = session.flow(image1[:, :, ::-1], image2[:, :, ::-1], iters=2, channels="bgr")
    assert np.array_equal(rgb, bgr)
    # Float images are quantised to the same 8-bit pixels, in either documented range.
    unit = session.flow(image1 / 255.0, image2.astype(np.float32) / 255, iters=2)
    assert np.array_equal(rgb, unit)
    full = session.flow(
        image1.astype(np.float32), image2.astype(np.float32), iters=2, float_scale=255
    )
    assert np.array_equal(rgb, full)
    # A crop (rows padded to the full width) is passed without a copy and reads the same.
    crop1, crop2 = image1[:, 3:], image2[:, 3:]
    assert np.array_equal(
        session.flow(crop1, crop2, iters=2),
        session.flow(np.ascontiguousarray(crop1), np.ascontiguousarray(crop2), iters=2),
    )
    # Misread channels change the flow: the order really reaches the engine.
    assert not np.array_equal(rgb, session.flow(image1, image2, iters=2, channels="bgr"))


def test_grayscale_is_three_equal_channels(small_engine):
    case = golden_case("raft_small", "128x160")
    gray1, gray2 = (img.mean(axis=2).astype(np.uint8) for img in (case["image1"], case["image2"]))
    session = small_engine.session()
    gray = session.flow(gray1, gray2, iters=2)
    stacked = session.flow(*(np.stack([g, g, g], axis=2) for g in (gray1, gray2)), iters=2)
    assert np.array_equal(gray, stacked)
    assert np.array_equal(gray, session.flow(gray1[:, :, None], gray2[:, :, None], iters=2))
    assert not np.array_equal(gray, session.flow(case["image1"], case["image2"], iters=2))


def test_timings_name_every_stage_in_order(small_engine):
    case = golden_case("raft_small", "128x160")
    flow, timings = small_engine.session().flow(
        case["image1"], case["image2"], iters=3, timings=True
    )
    assert flow.shape == (128, 160, 2)
    assert list(timings) == [
        "encoders",
        "correlation",
        "iteration 1",
        "iteration 2",
        "iteration 3",
        "upsampling",
    ]
    assert all(isinstance(ms, float) and ms >= 0 for ms in timings.values())


def test_warm_start_starts_from_the_previous_frame(small_engine):
    case = golden_case("raft_small", "128x160")
    pair = case["image1"], case["image2"]
    session = small_engine.session()
    cold = session.flow(*pair, iters=2)
    # A session's first frame, and the first after reset_warm_start, start cold.
    assert np.array_equal(cold, small_engine.session().flow(*pair, iters=2, warm_start=True))
    assert not np.array_equal(cold, session.flow(*pair, iters=2, warm_start=True))
    session.reset_warm_start()
    assert np.array_equal(cold, session.flow(*pair, iters=2, warm_start=True))
    assert session.stats["frames"] == 3


# --- errors -------------------------------------------------------------------------------


def expect_error(vkflow, code_name, call):
    with pytest.raises(vkflow.Error) as caught:
        call()
    assert caught.value.code == getattr(vkflow.ErrorCode, code_name)
    assert caught.value.code.name == code_name and int(caught.value.code) >= 0
    return caught.value


def test_errors_carry_the_library_code(vkflow, small_engine):
    session = small_engine.session()
    image = np.zeros((128, 160, 3), np.uint8)
    expect_error(vkflow, "kIo", lambda: vkflow.Engine("/nonexistent/weights.safetensors"))
    # The library's own size checks, passed through with their codes.
    error = expect_error(vkflow, "kInvalidArgument", lambda: session.flow(image, image[:, :144]))
    assert "differ in size" in str(error)
    small = np.zeros((100, 160, 3), np.uint8)
    expect_error(vkflow, "kInvalidArgument", lambda: session.flow(small, small))
    expect_error(vkflow, "kInvalidArgument", lambda: session.flow(image, image, iters=0))
    # Shapes and types the package refuses before the engine sees them.
    rgba = np.zeros((128, 160, 4), np.uint8)
    expect_error(vkflow, "kInvalidArgument", lambda: session.flow(rgba, rgba))
    flat = np.zeros(128 * 160 * 3, np.uint8)
    expect_error(vkflow, "kInvalidArgument", lambda: session.flow(flat, flat))
    ints = image.astype(np.int32)
    expect_error(vkflow, "kInvalidArgument", lambda: session.flow(ints, ints))
    bright = np.full((128, 160, 3), 2.0, np.float32)
    expect_error(vkflow, "kInvalidArgument", lambda: session.flow(bright, bright))
    expect_error(vkflow, "kInvalidArgument", lambda: session.flow(image, image, channels="rgba"))
    expect_error(vkflow, "kInvalidArgument", lambda: vkflow.Engine(precision="bf16"))
    expect_error(vkflow, "kIo", lambda: vkflow.io.read_flo("/nonexistent.flo"))


def test_missing_default_model_says_to_pass_weights(vkflow, monkeypatch, tmp_path):
    monkeypatch.setenv("VKFLOW_WEIGHTS", str(tmp_path / "none.safetensors"))
    error = expect_error(vkflow, "kIo", lambda: vkflow.Engine())
    assert error.hint == vkflow.ErrorHint.kPassWeights and "none.safetensors" in str(error)


def test_engine_reports_and_checks_the_architecture(vkflow, small_engine, golden_small):
    assert small_engine.architecture == "small"
    assert small_engine.device["name"] in [d["name"] for d in vkflow.list_devices()]
    error = expect_error(
        vkflow, "kInvalidArgument", lambda: vkflow.Engine(golden_small, model="large")
    )
    assert "large" in str(error)


# --- vkflow.io ----------------------------------------------------------------------------


def test_io_round_trips_and_agrees_with_the_python_reader(vkflow, tmp_path):
    rng = np.random.default_rng(7)
    flow = rng.uniform(-40, 40, (21, 34, 2)).astype(np.float32)
    valid = rng.uniform(size=(21, 34)) > 0.2
    vkflow.io.write_flo(tmp_path / "a.flo", flow, valid)
    back, back_valid = vkflow.io.read_flo(tmp_path / "a.flo")
    assert np.array_equal(back_valid, valid) and np.array_equal(back[valid], flow[valid])
    # The project's independent reader sees the same values (invalid pixels as 1e10).
    other = flow_io.read_flo(str(tmp_path / "a.flo"))
    assert np.array_equal(other[valid], flow[valid]) and (other[~valid] > 1e9).all()
    vkflow.io.write_pfm(tmp_path / "a.pfm", flow)
    assert np.array_equal(vkflow.io.read_flow(tmp_path / "a.pfm")[0], flow)
    vkflow.io.write_kitti_png(tmp_path / "a.png", flow, valid)
    kitti, kitti_valid = vkflow.io.read_kitti_png(tmp_path / "a.png")
    assert np.array_equal(kitti_valid, valid)
    assert np.abs(kitti - flow).max() <= 1 / 128 + 1e-6  # rounded to 1/64 px


def test_io_metrics_and_colours(vkflow):
    ground_truth = np.zeros((4, 5, 2), np.float32)
    estimate = ground_truth.copy()
    estimate[..., 0] = 3.0
    estimate[..., 1] = 4.0  # |error| = 5 px everywhere
    valid = np.ones((4, 5), bool)
    valid[0] = False
    metrics = vkflow.io.evaluate_flow(estimate, ground_truth, valid)
    assert metrics["epe"] == pytest.approx(5.0) and metrics["valid_pixels"] == 15
    assert metrics["px5"] == 0 and metrics["fl_all"] == 1.0
    assert vkflow.io.epe(estimate, estimate) == 0
    expect_error(vkflow, "kInvalidArgument", lambda: vkflow.io.epe(estimate, ground_truth[:3]))
    color = vkflow.io.flow_to_color(estimate)
    assert color.shape == (4, 5, 3) and color.dtype == np.uint8
    assert (vkflow.io.flow_to_color(ground_truth) == 255).all()  # zero flow is white
    assert vkflow.io.max_flow_radius(estimate) == pytest.approx(5.0)
