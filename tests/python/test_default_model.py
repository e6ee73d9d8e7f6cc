"""The shipped default model: its file, and the README's main command path on the example pair.

The ground truth of the example pair comes from its generator (scripts/make_example_pair.py),
not from any model, so the EPE bound checks that the shipped weights estimate motion.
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

DEFAULT = REPO / "weights" / "default.safetensors"
PAIR = REPO / "assets" / "example_pair"


def test_default_weights_are_shipped_as_f16_raft_small():
    assert DEFAULT.exists(), "weights/default.safetensors is missing"
    assert DEFAULT.stat().st_size < 4 << 20
    tensors, metadata = read_safetensors(str(DEFAULT))
    assert metadata.get("arch") == "small"
    assert {t.dtype for t in tensors.values()} == {np.dtype("<f2")}
    assert all(np.isfinite(t.astype(np.float32)).all() for t in tensors.values())


def test_readme_command_path_estimates_the_example_motion(tmp_path):
    binary = os.environ.get("VKFLOW_BIN")
    if not binary or not os.path.exists(binary):
        # CI builds the tool and runs this through ctest, which sets VKFLOW_BIN: never a skip there.
        state = f"{binary}, which is not a file" if binary else "unset"
        message = f"VKFLOW_BIN (the built vkflow tool; ctest sets it) is {state}"
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(message)
        pytest.skip(message)
    env = {k: v for k, v in os.environ.items() if k != "VKFLOW_WEIGHTS"}
    out = tmp_path / "example.flo"
    # No --weights: the tool must find weights/default.safetensors by itself.
    subprocess.run(
        [
            binary,
            "flow",
            str(PAIR / "frame_1.png"),
            str(PAIR / "frame_2.png"),
            "--iters",
            "24",
            "-o",
            str(out),
        ],
        check=True,
        env=env,
        capture_output=True,
    )
    gt = flow_io.read_flo(PAIR / "flow.flo")
    valid = flow_io.flo_valid(gt)
    epe = float(np.hypot(*(flow_io.read_flo(out) - gt)[valid].T).mean())
    zero = float(np.hypot(*gt[valid].T).mean())
    print(f"example pair: default model EPE {epe:.3f} px, zero flow {zero:.3f} px")
    # Measured 1.50 px at these 24 iterations against zero flow's 5.06 (lavapipe; the ninth
    # run gave 1.46, the stage 5 default 1.47, the first model 2.09). Bound 2.0 px: below the
    # first model, well clear of zero flow, and far above any device-to-device difference
    # (1e-5 px, the golden tests).
    assert epe < 2.0
