"""Run configuration: JSON files merged over DEFAULTS, ``${VAR}`` expanded in strings,
``--set key.sub=value`` overrides (values parsed as JSON, else kept as strings).

Environment defaults: VKFLOW_REPO (this repository), VKFLOW_SHARED (``<repo>/../shared``),
VKFLOW_RUNS (``<repo>/../runs``) and VKFLOW_DATASETS (``<repo>/datasets``), so the schedules
can name dataset roots and committed weights portably.
"""

from __future__ import annotations

import copy
import json
import os
import re
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
CONFIG_DIR = Path(__file__).resolve().parent / "configs"

DEFAULTS: dict = {
    "name": "run",
    "seed": 0,
    "output": "runs/${name}",
    "device": "auto",  # auto | cpu | cuda
    "amp": True,  # mixed precision, used on CUDA only
    "threads": 0,  # torch CPU threads (0 = leave torch's default)
    "model": {"arch": "raft_small", "init": None, "strict": True},
    "freeze_batchnorm": False,
    "data": {
        # each: {"dataset": name in datasets.DATASETS, "root": path, "weight": w, "args": {...}}
        "mixture": [],
        "crop": [368, 496],
        "augment": {},  # overrides of augment.SpatialConfig / JitterConfig fields
        "num_workers": 2,
    },
    "optim": {
        "lr": 4e-4,
        "batch_size": 6,  # per process
        "weight_decay": 1e-4,
        "eps": 1e-8,
        "steps": 100000,
        "clip": 1.0,
        "pct_start": 0.05,
        "anneal": "linear",
    },
    "loss": {"gamma": 0.8, "iters": 12, "max_flow": 400.0},
    "lowlight": {"enabled": False},
    "validation": {
        "every": 5000,
        "iters": 24,
        "sets": [],
    },  # sets: like data.mixture entries, plus "max_samples"
    "checkpoint_every": 5000,
    "log_every": 50,
    "stop_after": None,  # stop (checkpointed) after this many steps, as if interrupted
    # Budgets that end a run early as a finished one (checkpoint.pt and final.pt):
    "cpu_budget_s": None,  # process CPU seconds, summed over resumed attempts
    "wall_budget_s": None,  # wall seconds of this attempt
    "stop_at_utc": None,  # ISO time, e.g. "2026-12-16T20:05:00" (UTC unless a zone is given)
    "checkpoint_every_s": None,  # also checkpoint when this many wall seconds have passed
    "snapshot_every_cpu_s": None,  # model-only <output>/snapshots/cpuNNNNNN.pt at each multiple
    "save_rank_params": False,  # each rank writes params_rank<r>.pt at the end (DDP check)
}


def env_defaults() -> None:
    os.environ.setdefault("VKFLOW_REPO", str(REPO_ROOT))  # e.g. "${VKFLOW_REPO}/weights/..."
    os.environ.setdefault("VKFLOW_SHARED", str(REPO_ROOT.parent / "shared"))
    os.environ.setdefault("VKFLOW_DATASETS", str(REPO_ROOT / "datasets"))
    # Long runs keep their checkpoints outside the repository by default.
    os.environ.setdefault("VKFLOW_RUNS", str(REPO_ROOT.parent / "runs"))


def deep_merge(base: dict, override: dict) -> dict:
    out = copy.deepcopy(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def _expand(value, names: dict):
    if isinstance(value, str):
        value = re.sub(r"\$\{name\}", names["name"], value)
        return os.path.expandvars(value)
    if isinstance(value, list):
        return [_expand(v, names) for v in value]
    if isinstance(value, dict):
        return {k: _expand(v, names) for k, v in value.items()}
    return value


def apply_override(cfg: dict, assignment: str) -> None:
    if "=" not in assignment:
        raise ValueError(f"--set expects key=value, got {assignment!r}")
    key, raw = assignment.split("=", 1)
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = raw
    node = cfg
    parts = key.split(".")
    for part in parts[:-1]:
        node = node.setdefault(part, {})
    node[parts[-1]] = value


def resolve_path(path: str) -> Path:
    """A config argument: a file path, or the name of a file in training/configs."""
    candidate = Path(path)
    if candidate.exists():
        return candidate
    named = CONFIG_DIR / (path if path.endswith(".json") else f"{path}.json")
    if named.exists():
        return named
    raise FileNotFoundError(f"no config {path!r} (nor {named})")


def read_file(path: str, depth: int = 0) -> dict:
    """A config file; ``"extends": NAME`` merges it over another config first."""
    if depth > 8:
        raise ValueError("config 'extends' chain too deep")
    with open(resolve_path(path)) as f:
        values = json.load(f)
    base = values.pop("extends", None)
    return deep_merge(read_file(base, depth + 1), values) if base else values


def load_config(path: str | None = None, overrides: list[str] | None = None) -> dict:
    env_defaults()
    cfg = copy.deepcopy(DEFAULTS)
    if path is not None:
        cfg = deep_merge(cfg, read_file(path))
    for assignment in overrides or []:
        apply_override(cfg, assignment)
    return _expand(cfg, {"name": str(cfg["name"])})
