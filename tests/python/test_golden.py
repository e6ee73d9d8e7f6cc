"""vkflow.golden: recordings made from Python are byte for byte those `vkflow golden record`
makes (the same io library code; the C++ tool is the oracle), either tool checks the other's
recording with zero difference, and a tampered recording fails."""

import json

import numpy as np
import pytest

from package_support import cli, golden_images, import_vkflow, small_weights
from training import flow_io

ITERS = 2


@pytest.fixture(scope="module")
def vkflow():
    return import_vkflow()


@pytest.fixture(scope="module")
def recordings(vkflow, tmp_path_factory):
    """The same recording made by the package and by the tool."""
    root = tmp_path_factory.mktemp("golden")
    package, tool = root / "package", root / "tool"
    recorded = vkflow.golden.record(package, weights=small_weights(), iters=ITERS)
    run = cli("golden", "record", tool, "--weights", small_weights(), "--iters", ITERS)
    assert run.returncode == 0, run.stderr
    return package, tool, recorded


def test_record_writes_what_the_cli_writes(recordings):
    package, tool, recorded = recordings
    assert [(r["case"], r["output"], r["width"], r["height"]) for r in recorded] == [
        ("synthetic_160x128", "flow_low", 20, 16),
        ("synthetic_160x128", "flow_full", 160, 128),
        ("synthetic_197x130", "flow_low", 25, 17),
        ("synthetic_197x130", "flow_full", 197, 130),
    ]
    names = sorted(p.name for p in package.iterdir())
    assert names == sorted(p.name for p in tool.iterdir())
    assert "manifest.json" in names and "weights.safetensors" in names and len(names) == 10
    for name in names:
        assert (package / name).read_bytes() == (tool / name).read_bytes(), name
    manifest = json.loads((package / "manifest.json").read_text())
    assert manifest["format"] == "vkflow-golden-1"
    assert manifest["options"] == {
        "iterations": ITERS,
        "correlation": "auto",
        "padding": "centered",
    }


def test_each_checks_the_others_recording_exactly(vkflow, recordings):
    package, tool, _ = recordings
    report = vkflow.golden.check(tool, tolerance=0)
    assert report["passed"] and len(report["outputs"]) == 4
    assert all(o["ok"] and o["max_difference"] == 0 for o in report["outputs"])
    assert report["tolerance"] == 0 and report["device"]
    run = cli("golden", "check", package, "--tolerance", "0")
    assert run.returncode == 0, run.stdout + run.stderr
    assert "passed: 4 outputs" in run.stdout


def test_a_tampered_output_fails_and_the_tolerance_decides(vkflow, recordings, tmp_path):
    package, _, _ = recordings
    copy = tmp_path / "copy"
    copy.mkdir()
    for f in package.iterdir():
        (copy / f.name).write_bytes(f.read_bytes())
    flo = copy / "case1_flow_full.flo"
    flow = flow_io.read_flo(str(flo))
    flow[5, 7, 0] += 0.01  # one pixel by 0.01 px: over the default 1e-3, under 0.1
    flow_io.write_flo(str(flo), flow)
    report = vkflow.golden.check(copy)
    assert not report["passed"]
    failed = [(o["case"], o["output"]) for o in report["outputs"] if not o["ok"]]
    assert failed == [("synthetic_197x130", "flow_full")]
    worst = max(o["max_difference"] for o in report["outputs"])
    assert worst == pytest.approx(0.01, abs=1e-6)
    assert vkflow.golden.check(copy, tolerance=0.1)["passed"]


def test_given_inputs_and_refusals(vkflow, tmp_path):
    first, second = golden_images()
    paths = [tmp_path / "first.png", tmp_path / "second.png"]
    for path, image in zip(paths, (first, second)):
        vkflow.io.write_png(path, image)
    from_files, from_arrays = tmp_path / "files", tmp_path / "arrays"
    vkflow.golden.record(from_files, weights=small_weights(), inputs=[paths], iters=1)
    vkflow.golden.record(
        from_arrays, weights=small_weights(), inputs=[("first.png", first, second)], iters=1
    )
    for name in ("manifest.json", "case0_flow_full.flo", "case0_image2.png"):
        assert (from_files / name).read_bytes() == (from_arrays / name).read_bytes(), name
    assert json.loads((from_files / "manifest.json").read_text())["cases"][0]["name"] == "first.png"

    with pytest.raises(vkflow.Error) as caught:
        vkflow.golden.check(tmp_path / "nothing-here")
    assert caught.value.code == vkflow.ErrorCode.kIo
    assert "not a golden recording" in str(caught.value)
    manifest = json.loads((from_files / "manifest.json").read_text())
    manifest["cases"][0]["image1"] = "../first.png"
    (from_files / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(vkflow.Error) as caught:
        vkflow.golden.check(from_files)
    assert caught.value.code == vkflow.ErrorCode.kFormat and '".."' in str(caught.value)
    with pytest.raises(vkflow.Error):
        vkflow.golden.record(tmp_path / "x", weights=small_weights(), inputs=[], iters=1)
    small = np.zeros((64, 64, 3), dtype=np.uint8)
    with pytest.raises(vkflow.Error) as caught:
        vkflow.golden.record(tmp_path / "y", weights=small_weights(), inputs=[("s", small, small)])
    assert caught.value.code == vkflow.ErrorCode.kInvalidArgument
