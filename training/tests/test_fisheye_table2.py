"""The Table 2 recipe (training.experiments.fisheye_table2): its two runs differ only in
their data, and that data is what the recipe says."""

import numpy as np

from training import train
from training.experiments import fisheye_table2 as table2

from .conftest import require_shared


def test_finetune_and_joint_differ_only_in_their_mixture(tmp_path):
    require_shared("data/fisheye/synwoodscape/FV.json")
    finetune = table2.run_config("finetune", tmp_path, 100, 0)
    joint = table2.run_config("joint", tmp_path, 100, 0)
    assert finetune["model"]["init"] == {"authors": str(table2.CHECKPOINT)}
    for cfg in (finetune, joint):
        assert cfg["optim"]["steps"] == 100 and cfg["data"]["crop"] == [192, 256]

    def strip(cfg):
        return {k: v for k, v in cfg.items() if k not in ("name", "output", "data")}

    assert strip(finetune) == strip(joint)

    fisheye_only = train.build_mixture(finetune)
    assert len(fisheye_only.datasets) == 1 and fisheye_only.datasets[0].variant == "fisheye"
    assert len(fisheye_only.datasets[0].cameras) == len(table2.TRAIN_CAMERAS) == 5
    mixed = train.build_mixture(joint)
    assert [d.variant for d in mixed.datasets] == ["fisheye", "pinhole"]
    drawn = np.array(mixed.draw(np.random.default_rng(0), 4000)) >= mixed.offsets[1]
    assert abs(drawn.mean() - 0.35) < 0.03  # the pinhole share


def test_table_rows_and_columns():
    results = {
        (m, key): {"epe": 1.0 + i, "fl_all": 0.25, "per_sample": [{}] * 3}
        for i, m in enumerate(("official", "joint"))
        for _, key in table2.COLUMNS
    }
    del results[("joint", "mvl")]
    text = table2.table2(results, ["official", "joint"])
    lines = text.splitlines()
    assert lines[2].startswith(
        "| official | 1.000 | 1.000 | 1.000 | 1.000 | 1.000 | 1.000 / 25.0 % |"
    )
    assert lines[3] == "| joint | 2.000 | – | 2.000 | 2.000 | 2.000 | 2.000 / 25.0 % |"
    assert "KITTI 2015 3" in text
