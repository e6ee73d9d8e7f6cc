"""Checks of the golden fixture script: files, shapes, metadata, and that the captured
intermediates are consistent with torchvision run directly.

Run from the repository root:  /usr/bin/python3 -m pytest tests/golden/test_make_golden.py
"""

import os
import sys

import numpy as np
import pytest
import torch
import torch.nn.functional as F

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.dirname(os.path.dirname(HERE)))

import make_golden as mg  # noqa: E402
from weights.convert import load_into_torchvision, read_safetensors  # noqa: E402


@pytest.fixture(scope="module")
def outdir(tmp_path_factory):
    path = tmp_path_factory.mktemp("golden")
    assert mg.main(["make_golden.py", str(path)]) == 0
    return path


def load_case(outdir, model, height, width):
    return read_safetensors(os.path.join(outdir, f"{model}_{height}x{width}.safetensors"))


@pytest.mark.parametrize("model", ["raft_large", "raft_small"])
@pytest.mark.parametrize("height,width", mg.CASES)
def test_case_contents(outdir, model, height, width):
    tensors, metadata = load_case(outdir, model, height, width)
    assert metadata["iterations"] == "12" and metadata["model"] == model
    padded_h, padded_w = -(-height // 8) * 8, -(-width // 8) * 8
    low = (1, 2, padded_h // 8, padded_w // 8)
    feature_c, context_c, corr_c = (256, 128, 324) if model == "raft_large" else (128, 64, 196)
    hidden_c = 128 if model == "raft_large" else 96
    expected = {
        "image1": (height, width, 3),
        "image2": (height, width, 3),
        "fmap1": (1, feature_c) + low[2:],
        "fmap2": (1, feature_c) + low[2:],
        "hidden0": (1, hidden_c) + low[2:],
        "context": (1, context_c) + low[2:],
        "corr0": (1, corr_c) + low[2:],
        "flow_low_1": low,
        "flow_low": low,
        "flow_up": (1, 2, height, width),
        "pad": (4,),
    }
    assert {k: v.shape for k, v in tensors.items()} == expected
    assert tensors["image1"].dtype == np.uint8 and tensors["pad"].dtype == np.int32
    top, bottom, left, right = tensors["pad"]
    assert top + bottom == padded_h - height and left + right == padded_w - width
    assert 0 <= bottom - top <= 1 and 0 <= right - left <= 1  # centred
    assert metadata["pad"] == ",".join(str(p) for p in tensors["pad"])
    assert np.all(np.isfinite(tensors["flow_up"]))


def test_padded_case_needs_padding(outdir):
    tensors, _ = load_case(outdir, "raft_large", 130, 197)
    assert list(tensors["pad"]) == [3, 3, 1, 2]


def test_outputs_match_a_direct_torchvision_run(outdir):
    """flow_up is the 12-iteration prediction and flow_low its low-resolution flow, even
    though the script runs one extra iteration to read coords1 - coords0."""
    weights, _ = read_safetensors(os.path.join(outdir, "raft_small_weights.safetensors"))
    model = load_into_torchvision(weights)
    tensors, _ = load_case(outdir, "raft_small", 130, 197)
    pad = tuple(int(p) for p in tensors["pad"])
    with torch.no_grad():
        flows = model(
            mg.to_input(tensors["image1"], pad),
            mg.to_input(tensors["image2"], pad),
            num_flow_updates=12,
        )
    top, bottom, left, right = pad
    direct = flows[-1][:, :, top : flows[-1].shape[2] - bottom, left : flows[-1].shape[3] - right]
    assert torch.equal(direct, torch.from_numpy(tensors["flow_up"]))
    # RAFT-small upsamples by 8 × bilinear (align_corners=True): flow_up follows from flow_low.
    # The interpolation is recomputed in the same float32 ops, so 1e-5 px covers any reordering.
    upsampled = 8 * F.interpolate(
        torch.from_numpy(tensors["flow_low"]), scale_factor=8, mode="bilinear", align_corners=True
    )
    upsampled = upsampled[
        :, :, top : upsampled.shape[2] - bottom, left : upsampled.shape[3] - right
    ]
    assert torch.allclose(upsampled, direct, atol=1e-5)


def test_weights_file_is_the_seeded_model(outdir):
    weights, metadata = read_safetensors(os.path.join(outdir, "raft_large_weights.safetensors"))
    assert metadata["arch"] == "large"
    model = mg.seeded_model("large", int(metadata["source"].split("seed ")[1].rstrip(")")))
    for key, value in model.state_dict().items():
        if not key.endswith("num_batches_tracked"):
            np.testing.assert_array_equal(weights[key], value.numpy(), err_msg=key)
    # Batch-norm statistics are randomised, so folding them matters.
    assert not np.allclose(weights["context_encoder.convnormrelu.1.running_var"], 1.0)
