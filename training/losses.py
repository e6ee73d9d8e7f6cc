"""Training losses and flow metrics (docs/ARCHITECTURE.md §6 and §8)."""

from __future__ import annotations

from typing import Sequence

import numpy as np
import torch

MAX_FLOW = 400.0


def supervision_mask(
    flow_gt: torch.Tensor, valid: torch.Tensor, max_flow: float = MAX_FLOW
) -> torch.Tensor:
    """B×H×W float: valid pixels with |f_gt| < max_flow."""
    return ((valid > 0.5) & (flow_gt.norm(dim=1) < max_flow)).to(flow_gt.dtype)


def sequence_loss(
    predictions: Sequence[torch.Tensor],
    flow_gt: torch.Tensor,
    valid: torch.Tensor,
    gamma: float = 0.8,
    max_flow: float = MAX_FLOW,
) -> torch.Tensor:
    """L_s = Σ_i γ^(N−i) · mean over supervised pixels of ‖f_i − f_gt‖₁ (|u| + |v|)."""
    mask = supervision_mask(flow_gt, valid, max_flow)
    count = mask.sum().clamp(min=1.0)
    total = flow_gt.new_zeros(())
    n = len(predictions)
    for i, flow in enumerate(predictions):
        l1 = (flow.float() - flow_gt).abs().sum(dim=1)
        total = total + gamma ** (n - 1 - i) * (l1 * mask).sum() / count
    return total


def brightness_loss(flow_clean: torch.Tensor, flow_degraded: torch.Tensor) -> torch.Tensor:
    """L_b = mean over pixels of ‖E(I) − E(I′)‖₂² on the final predictions."""
    return (flow_clean.float() - flow_degraded.float()).pow(2).sum(dim=1).mean()


@torch.no_grad()
def flow_metrics(
    flow: torch.Tensor, flow_gt: torch.Tensor, valid: torch.Tensor, max_flow: float = 1e9
) -> dict[str, float]:
    """EPE, 1/3/5 px accuracy and KITTI Fl-all (EPE > 3 px and > 5 % of |gt|), over valid px."""
    epe = (flow.float() - flow_gt).norm(dim=1)
    mask = supervision_mask(flow_gt, valid, max_flow) > 0
    e, mag = epe[mask], flow_gt.norm(dim=1)[mask]
    if e.numel() == 0:
        return {
            "epe": float("nan"),
            "1px": float("nan"),
            "3px": float("nan"),
            "5px": float("nan"),
            "fl_all": float("nan"),
            "pixels": 0,
        }
    outlier = (e > 3.0) & (e > 0.05 * mag)
    return {
        "epe": float(e.mean()),
        "1px": float((e < 1).float().mean()),
        "3px": float((e < 3).float().mean()),
        "5px": float((e < 5).float().mean()),
        "fl_all": float(outlier.float().mean()),
        "pixels": int(e.numel()),
    }


def flow_metrics_hw(flow, flow_gt, valid) -> dict[str, float]:
    """flow_metrics for one H×W×2 numpy flow against H×W×2 ground truth and an H×W mask."""

    def tensor(a):
        return torch.from_numpy(np.ascontiguousarray(a, np.float32)).permute(2, 0, 1)[None]

    return flow_metrics(
        tensor(flow), tensor(flow_gt), torch.from_numpy(np.asarray(valid, np.float32))[None]
    )
