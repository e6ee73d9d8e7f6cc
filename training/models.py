"""Estimators: any nn.Module called as ``model(img1, img2, iters)`` that returns the list
of per-iteration flows (B×2×H×W, u right, v down) can be trained. Images reach it
normalised as ``2·x − 1`` for x in [0, 1] (RAFT's ``2·(x/255) − 1``).

Provided: torchvision's RAFT large and small, from scratch, from a vkflow safetensors
file, from the RAFT authors' checkpoint, or from a training checkpoint of this package.
"""

from __future__ import annotations

import pickle

from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn


def _torchvision_raft(arch: str) -> nn.Module:
    from torchvision.models.optical_flow import raft_large, raft_small

    builders = {"raft_large": raft_large, "raft_small": raft_small}
    if arch not in builders:
        raise ValueError(f"unknown architecture {arch!r}; expected one of {sorted(builders)}")
    return builders[arch](weights=None, progress=False)


def _converter():
    """The one authors→canonical name mapping and the safetensors I/O live in weights/."""
    try:
        from weights import convert
    except ImportError as err:  # pragma: no cover - depends on the repository state
        raise ImportError(
            "weights/convert.py (the checkpoint converter) is required for this initialisation"
        ) from err
    return convert


def load_authors_checkpoint(path: str | Path) -> dict[str, torch.Tensor]:
    """The RAFT authors' .pth (``module.fnet.conv1.weight`` names) in canonical names."""
    convert = _converter()
    return convert.authors_to_canonical(convert.load_checkpoint(str(path)))


def load_safetensors(path: str | Path) -> dict[str, torch.Tensor]:
    tensors, _ = _converter().read_safetensors(str(path))
    return {name: torch.as_tensor(value) for name, value in tensors.items()}


def load_trusted(path: str | Path, map_location="cpu"):
    """torch.load of a checkpoint this package wrote. Newer PyTorch defaults to
    weights_only=True, which rejects the scheduler state older versions pickled."""
    return torch.load(str(path), map_location=map_location, weights_only=False)


# What reading an unreadable, truncated or foreign checkpoint raises: the command-line tools
# report these as errors instead of tracebacks.
CHECKPOINT_ERRORS = (
    OSError,
    ValueError,
    KeyError,
    ImportError,
    RuntimeError,
    EOFError,
    pickle.UnpicklingError,
)


def load_training_checkpoint(path: str | Path) -> dict[str, torch.Tensor]:
    state = load_trusted(path)
    if isinstance(state, dict) and "model" in state:
        state = state["model"]
    return {k[len("module.") :] if k.startswith("module.") else k: v for k, v in state.items()}


def build_model(cfg: dict) -> nn.Module:
    """cfg: {"arch": "raft_small" | "raft_large", "init": null | {"authors": PATH} |
    {"safetensors": PATH} | {"checkpoint": PATH}, "strict": true}."""
    model = _torchvision_raft(cfg.get("arch", "raft_small"))
    init = cfg.get("init") or {}
    if len(init) > 1:
        raise ValueError("model.init takes one source")
    loaders = {
        "authors": load_authors_checkpoint,
        "safetensors": load_safetensors,
        "checkpoint": load_training_checkpoint,
    }
    for kind, path in init.items():
        if kind not in loaders:
            raise ValueError(f"unknown model.init source {kind!r}")
        state = loaders[kind](path)
        # Canonical files omit num_batches_tracked, which eval-mode batch norm never reads.
        for key, value in model.state_dict().items():
            if key.endswith("num_batches_tracked"):
                state.setdefault(key, value)
        missing, unexpected = model.load_state_dict(state, strict=cfg.get("strict", True))
        if missing or unexpected:
            print(f"model init from {kind}: missing {missing}, unexpected {unexpected}")
    return model


def freeze_batchnorm(model: nn.Module) -> None:
    """Keep batch-norm layers in eval mode (running statistics fixed), as after Chairs."""
    for module in model.modules():
        if isinstance(module, nn.modules.batchnorm._BatchNorm):
            module.eval()


def normalize(img: torch.Tensor) -> torch.Tensor:
    return 2.0 * img - 1.0


class Padder:
    """Pads to a multiple of 8 by edge replication: centred, or bottom-only (KITTI mode)."""

    def __init__(self, height: int, width: int, bottom_only: bool = False, multiple: int = 8):
        pad_h = (-height) % multiple
        pad_w = (-width) % multiple
        if bottom_only:
            self.pad = [pad_w // 2, pad_w - pad_w // 2, 0, pad_h]
        else:
            self.pad = [pad_w // 2, pad_w - pad_w // 2, pad_h // 2, pad_h - pad_h // 2]
        self.height, self.width = height, width

    def __call__(self, img: torch.Tensor) -> torch.Tensor:
        return F.pad(img, self.pad, mode="replicate")

    def crop(self, flow: torch.Tensor) -> torch.Tensor:
        left, _, top, _ = self.pad
        return flow[..., top : top + self.height, left : left + self.width]


@torch.no_grad()
def estimate(
    model: nn.Module, img1: torch.Tensor, img2: torch.Tensor, iters: int, bottom_only: bool = False
) -> torch.Tensor:
    """Final flow for B×3×H×W images in [0, 1] of any size (padded, then cropped back)."""
    padder = Padder(img1.shape[-2], img1.shape[-1], bottom_only)
    flows = model(normalize(padder(img1)), normalize(padder(img2)), iters)
    return padder.crop(flows[-1])
