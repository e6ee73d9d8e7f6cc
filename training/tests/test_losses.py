"""The training loss and the evaluation metrics (training.losses), on flows whose errors are
known by construction."""

import math

import numpy as np
import torch

from training import losses


def test_metrics_on_known_errors():
    gt = np.zeros((2, 4, 2), np.float32)
    gt[..., 0] = 10.0
    est = gt.copy()
    est[0, 0] = (10.0, 4.0)  # error 4 px on |gt| 10: an Fl outlier (> 3 px and > 5 %)
    est[0, 1] = (12.0, 0.0)  # error 2 px: within 3 px
    est[1, 3] = (1e3, 0.0)  # masked out below
    valid = np.ones((2, 4), bool)
    valid[1, 3] = False
    m = losses.flow_metrics_hw(est, gt, valid)

    def close(a, b):
        return math.isclose(a, b, rel_tol=1e-6)  # float32 means

    assert m["pixels"] == 7
    assert close(m["epe"], 6.0 / 7)
    assert close(m["1px"], 5 / 7) and close(m["3px"], 6 / 7) and m["5px"] == 1.0
    assert close(m["fl_all"], 1 / 7)
    assert math.isnan(losses.flow_metrics_hw(est, gt, np.zeros((2, 4), bool))["epe"])


def test_sequence_loss_against_a_hand_computed_case():
    # One row of 4 pixels, flow as (u, v) per pixel. Pixels 0 and 1 are supervised; pixel 2
    # moves 500 px (over max_flow 400) and pixel 3 is not valid: their huge errors must not count.
    def flow(*uv):
        return torch.tensor(uv, dtype=torch.float32).T.reshape(1, 2, 1, 4)

    gt = flow((1, 0), (0, 2), (500, 0), (0, 0))
    valid = torch.tensor([[[1.0, 1.0, 1.0, 0.0]]])
    predictions = [
        flow((0, 0), (0, 0), (0, 0), (0, 0)),  # L1 errors 1 and 2: mean 1.5
        flow((1.5, -0.5), (0.5, 1.5), (1e3, 0), (1e3, 1e3)),  # |0.5|+|0.5| each: mean 1.0
        flow((0, 1), (0, 2), (0, 0), (-1e3, 0)),  # (−1, +1): L1 2 (L2 would be √2); 0: mean 1.0
    ]
    # γ = 0.5 over N = 3 predictions: weights γ², γ, 1 from the first to the last.
    expected = 0.25 * 1.5 + 0.5 * 1.0 + 1.0 * 1.0
    loss = losses.sequence_loss(predictions, gt, valid, gamma=0.5, max_flow=400.0)
    assert loss.shape == () and math.isclose(float(loss), expected, rel_tol=1e-6), float(loss)

    # With a larger max_flow, pixel 2 is supervised too: its L1 errors 500, 500, 500 join in.
    wider = losses.sequence_loss(predictions, gt, valid, gamma=0.5, max_flow=600.0)
    expected_wider = 0.25 * (1 + 2 + 500) / 3 + 0.5 * (1 + 1 + 500) / 3 + (2 + 0 + 500) / 3
    assert math.isclose(float(wider), expected_wider, rel_tol=1e-6), float(wider)

    # Nothing supervised: zero, not NaN.
    none = losses.sequence_loss(predictions, gt, torch.zeros_like(valid), gamma=0.5)
    assert float(none) == 0.0
