"""Tests of weights/convert.py: round trips through torchvision, the authors' naming, fp16,
and the official RAFT-small checkpoint's accuracy after conversion.

Run from the repository root:  /usr/bin/python3 -m pytest tests/python/test_convert.py
"""

import json
import os
import re
import struct
import subprocess
import sys

import numpy as np
import pytest
import torch

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, REPO)

from weights import convert as cv  # noqa: E402

torch.set_num_threads(1)

SHARED = os.environ.get("VKFLOW_SHARED") or os.path.join(REPO, "..", "shared")
OFFICIAL_SMALL = os.path.join(SHARED, "weights", "raft-small.pth")


def require_shared(path):
    """Fail under CI=true when shared data is missing, skip otherwise."""
    if not os.path.exists(path):
        if os.environ.get("CI") == "true":
            pytest.fail(f"missing shared file {path}")
        pytest.skip(f"shared file not present: {path}")


def seeded_torchvision(arch, seed=0):
    torch.manual_seed(seed)
    model = cv.build_torchvision(arch)
    # Non-trivial batch-norm statistics so a dropped or swapped BN tensor changes the flow.
    for module in model.modules():
        if isinstance(module, torch.nn.BatchNorm2d):
            module.running_mean.uniform_(-0.3, 0.3)
            module.running_var.uniform_(0.5, 2.0)
            module.weight.data.uniform_(0.5, 1.5)
            module.bias.data.uniform_(-0.3, 0.3)
    return model.eval()


def flow_of(model, iterations=4, size=(128, 160)):
    image1, image2 = cv.random_image_pair(*size, seed=3)
    with torch.no_grad():
        return model(image1, image2, num_flow_updates=iterations)[-1]


def header_of(path):
    with open(path, "rb") as f:
        (length,) = struct.unpack("<Q", f.read(8))
        return length, json.loads(f.read(length))


# An authors'-style state dict written from the RAFT authors' module names, independently of
# the converter's table: fnet/cnet, conv1/norm1/conv2 stems, convN/normN in blocks, the large
# block's skip norm registered twice (norm3 and downsample.1), encoder.convc/convf, gru.convz
# (small) or convz1/convz2 (large), mask.0/mask.2, a "module." prefix from DataParallel.
def to_authors_naming(state_dict, arch):
    authors = {}
    for key, value in state_dict.items():
        name = key.replace("feature_encoder.", "fnet.").replace("context_encoder.", "cnet.")
        name = re.sub(r"^(fnet|cnet)\.convnormrelu\.0\.", r"\1.conv1.", name)
        name = re.sub(r"^(fnet|cnet)\.convnormrelu\.1\.", r"\1.norm1.", name)
        name = re.sub(r"^(fnet|cnet)\.conv\.", r"\1.conv2.", name)
        name = re.sub(r"\.convnormrelu(\d)\.0\.", r".conv\1.", name)
        name = re.sub(r"\.convnormrelu(\d)\.1\.", r".norm\1.", name)
        name = re.sub(r"motion_encoder\.convcorr(\d)\.0\.", r"encoder.convc\1.", name)
        name = re.sub(r"motion_encoder\.convflow(\d)\.0\.", r"encoder.convf\1.", name)
        name = name.replace("motion_encoder.conv.0.", "encoder.conv.")
        gate_suffix = (lambda n: n) if arch == "large" else (lambda n: "")
        name = re.sub(
            r"recurrent_block\.convgru(\d)\.conv([zrq])\.",
            lambda m: f"gru.conv{m.group(2)}{gate_suffix(m.group(1))}.",
            name,
        )
        name = name.replace("mask_predictor.convrelu.0.", "update_block.mask.0.")
        name = name.replace("mask_predictor.conv.", "update_block.mask.2.")
        authors["module." + name] = value.clone()
        if ".downsample.1." in name:
            authors["module." + name.replace(".downsample.1.", ".norm3.")] = value.clone()
    return authors


# --- safetensors -----------------------------------------------------------------------


def test_safetensors_round_trip_and_alignment(tmp_path):
    tensors = {
        "f32": np.arange(6, dtype=np.float32).reshape(2, 3),
        "f16": np.array([1.0, -0.5], dtype=np.float16),
        "u8": np.array([[0, 255, 7]], dtype=np.uint8),
        "i32": np.array([3, -1], dtype=np.int32),
    }
    path = str(tmp_path / "t.safetensors")
    cv.write_safetensors(path, tensors, {"k": "v"})
    length, header = header_of(path)
    assert length % 8 == 0
    assert header["__metadata__"] == {"k": "v"}
    assert header["u8"]["dtype"] == "U8" and header["f16"]["dtype"] == "F16"
    read, metadata = cv.read_safetensors(path)
    assert metadata == {"k": "v"}
    for name, array in tensors.items():
        assert read[name].dtype == array.dtype
        np.testing.assert_array_equal(read[name], array)


# --- torchvision state dicts -----------------------------------------------------------


@pytest.mark.parametrize("arch", ["small", "large"])
def test_torchvision_round_trip(tmp_path, arch):
    model = seeded_torchvision(arch, seed=1)
    path = str(tmp_path / f"{arch}.safetensors")
    assert cv.convert(model.state_dict(), path, source="unit test") == arch

    tensors, metadata = cv.read_safetensors(path)
    assert metadata == {"format": "vkflow-raft", "arch": arch, "source": "unit test"}
    assert not any(k.endswith("num_batches_tracked") for k in tensors)
    reloaded = cv.load_into_torchvision(tensors)
    expected = model.state_dict()
    for key, value in reloaded.state_dict().items():
        if not key.endswith("num_batches_tracked"):
            assert torch.equal(value, expected[key]), key


def test_pickled_module_through_the_cli(tmp_path):
    model = seeded_torchvision("small", seed=2)
    source = tmp_path / "whole_module.pth"
    torch.save(model, source)
    output = tmp_path / "out.safetensors"
    result = subprocess.run(
        [sys.executable, "-m", "weights.convert", str(source), str(output), "--verify"],
        cwd=REPO,
        capture_output=True,
        text=True,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "max |flow difference| = 0 px" in result.stdout
    tensors, metadata = cv.read_safetensors(str(output))
    assert metadata["source"] == "whole_module.pth"
    assert torch.equal(flow_of(cv.load_into_torchvision(tensors)), flow_of(model))


# --- the authors' naming ---------------------------------------------------------------


@pytest.mark.parametrize("arch", ["small", "large"])
def test_authors_naming_gives_the_same_flow(tmp_path, arch):
    model = seeded_torchvision(arch, seed=4)
    authors = to_authors_naming(model.state_dict(), arch)
    path = str(tmp_path / "authors.safetensors")
    assert cv.convert(authors, path, source="authors-style") == arch
    tensors, _ = cv.read_safetensors(path)
    converted = cv.load_into_torchvision(tensors)
    # Same weights in the same torchvision graph: the flows are bit-identical.
    assert torch.equal(flow_of(converted), flow_of(model))


def test_authors_skip_norm_aliases_must_agree():
    authors = to_authors_naming(seeded_torchvision("large").state_dict(), "large")
    key = "module.cnet.layer2.0.norm3.running_var"
    assert key in authors
    authors[key] = authors[key] + 1.0
    with pytest.raises(ValueError, match="norm3"):
        cv.authors_to_canonical(authors)


def test_unrecognised_tensor_is_rejected():
    authors = to_authors_naming(seeded_torchvision("small").state_dict(), "small")
    authors["module.extra_head.weight"] = torch.zeros(1)
    with pytest.raises(ValueError, match="extra_head"):
        cv.authors_to_canonical(authors)


# --- fp16 --------------------------------------------------------------------------------


def test_fp16(tmp_path):
    model = seeded_torchvision("large", seed=5)
    state = model.state_dict()
    path = str(tmp_path / "half.safetensors")
    cv.convert(state, path, source="fp16 test", fp16=True)
    _, header = header_of(path)
    dtypes = {entry["dtype"] for name, entry in header.items() if name != "__metadata__"}
    assert dtypes == {"F16"}
    tensors, _ = cv.read_safetensors(path)
    for name, array in tensors.items():
        np.testing.assert_array_equal(array, state[name].half().numpy(), err_msg=name)
    # Half rounding (2^-11 relative per weight) on a well-posed shifted texture moves the
    # flow by ~1e-3 px; 0.05 px still fails for any real mapping error.
    assert cv.compare_flows(state, path, iterations=6) < 0.05


# --- the official RAFT-small checkpoint ------------------------------------------------


def read_flo(path):
    data = np.fromfile(path, dtype=np.float32)
    assert data[0] == np.float32(202021.25)
    width, height = data[1:3].view(np.int32)
    return data[3:].reshape(height, width, 2)


def read_image(path):
    import cv2

    rgb = cv2.imread(path, cv2.IMREAD_COLOR)[:, :, ::-1].copy()
    return 2.0 * (torch.from_numpy(rgb).permute(2, 0, 1)[None].float() / 255.0) - 1.0


def test_official_small_checkpoint_accuracy(tmp_path):
    require_shared(OFFICIAL_SMALL)
    chairs = os.path.join(SHARED, "data", "chairs")
    require_shared(os.path.join(chairs, "0000001-gt.flo"))
    path = str(tmp_path / "raft_small.safetensors")
    assert cv.convert_file(OFFICIAL_SMALL, path) == "small"
    tensors, metadata = cv.read_safetensors(path)
    assert metadata["source"] == "raft-small.pth"
    assert sum(a.size for a in tensors.values()) == 990_162
    model = cv.load_into_torchvision(tensors)

    image1 = read_image(os.path.join(chairs, "0000001-img0.ppm"))
    image2 = read_image(os.path.join(chairs, "0000001-img1.ppm"))
    with torch.no_grad():
        flow = model(image1, image2, num_flow_updates=24)[-1][0].permute(1, 2, 0).numpy()
    epe = np.linalg.norm(flow - read_flo(os.path.join(chairs, "0000001-gt.flo")), axis=2).mean()
    # shared/README.md: 0.967 for this pair (24 iterations, fp32 torchvision), printed to
    # 3 decimals; a wrong mapping (e.g. swapped GRU gates) gives EPE of several pixels.
    assert abs(epe - 0.967) < 0.002, epe


def test_official_small_checkpoint_cli_fp16_verify(tmp_path):
    require_shared(OFFICIAL_SMALL)
    output = tmp_path / "raft_small_fp16.safetensors"
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "weights.convert",
            OFFICIAL_SMALL,
            str(output),
            "--fp16",
            "--verify",
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "RAFT-small fp16" in result.stdout
    _, header = header_of(output)
    assert header["__metadata__"]["arch"] == "small"
