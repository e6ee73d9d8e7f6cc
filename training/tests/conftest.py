"""Shared helpers for the trainer's tests.

Real data comes from the project's shared folder (env VKFLOW_SHARED, default
``<repo>/../shared``): a test that needs it fails when CI=true and it is missing, and is
skipped otherwise. Tests marked ``slow`` are skipped under CI=true.
"""

import os
from pathlib import Path

import pytest
import torch

REPO = Path(__file__).resolve().parents[2]


def shared_dir() -> Path:
    return Path(os.environ.get("VKFLOW_SHARED", REPO.parent / "shared"))


def in_ci() -> bool:
    return os.environ.get("CI", "").lower() == "true"


def require_shared(relative: str) -> Path:
    path = shared_dir() / relative
    if not path.exists():
        message = f"shared test data {path} is missing"
        if in_ci():
            pytest.fail(message)
        pytest.skip(message)
    return path


def require_vkflow_bin() -> str:
    """The built vkflow tool, which ctest passes as VKFLOW_BIN: a test without it fails under
    CI=true (CI builds the tool and runs these tests through ctest) and is skipped otherwise."""
    binary = os.environ.get("VKFLOW_BIN")
    if not binary or not os.path.exists(binary):
        state = f"{binary}, which is not a file" if binary else "unset"
        message = f"VKFLOW_BIN (the built vkflow tool; ctest sets it) is {state}"
        if in_ci():
            pytest.fail(message)
        pytest.skip(message)
    return binary


def pytest_configure(config):
    config.addinivalue_line(
        "markers", "slow: longer than a few seconds per test; skipped when CI=true"
    )
    torch.set_num_threads(1)  # the machine's cores are shared with the C++ build


def pytest_collection_modifyitems(config, items):
    if not in_ci():
        return
    skip = pytest.mark.skip(reason="slow test; CI=true")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)
