"""The evaluation metrics (training.losses.flow_metrics and its numpy entry), on flows whose
errors are known by construction."""

import math

import numpy as np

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
