"""Shared by the package's test files: where the build and the fixtures are, and skipping (or,
in CI, failing) when they are missing. ctest (python_tests) sets PYTHONPATH to the build tree's
package and VKFLOW_BIN, VKFLOW_GOLDEN to the tool and the fixture folder."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from weights.convert import read_safetensors  # noqa: E402

GOLDEN = Path(os.environ.get("VKFLOW_GOLDEN", REPO / "build" / "golden"))


def missing(message):
    """Skip for a user without the build or the fixtures; fail in CI, which has both."""
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(message)
    pytest.skip(message)


def require(path, what):
    if not Path(path).exists():
        missing(f"{what} is missing: {path}")
    return Path(path)


def import_vkflow():
    try:
        import vkflow
    except ImportError as error:
        missing(
            f"the vkflow package is not importable ({error}); ctest puts the build's on PYTHONPATH"
        )
    return vkflow


def small_weights():
    return require(GOLDEN / "raft_small_weights.safetensors", "golden fixture weights")


def golden_images(size="128x160"):
    """The two RGB images of a golden fixture (H x W x 3 uint8)."""
    tensors, _ = read_safetensors(
        str(require(GOLDEN / f"raft_small_{size}.safetensors", "golden fixture"))
    )
    return tensors["image1"], tensors["image2"]


def cli(*args):
    """Runs the vkflow tool; its CompletedProcess (text output)."""
    binary = os.environ.get("VKFLOW_BIN", "")
    require(binary or "<VKFLOW_BIN unset>", "the vkflow tool (VKFLOW_BIN)")
    return subprocess.run([binary, *map(str, args)], capture_output=True, text=True)


def bitwise_equal(a, b):
    a, b = np.asarray(a, dtype=np.float32), np.asarray(b, dtype=np.float32)
    return a.shape == b.shape and np.array_equal(a.view(np.uint32), b.view(np.uint32))
