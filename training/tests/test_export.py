import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch

from training import export, flow_io, models
from training.config import load_config
from training.train import train

from .conftest import REPO, in_ci, require_shared


def vkflow_binary() -> Path:
    path = Path(os.environ.get("VKFLOW_BIN", REPO / "build" / "cli" / "vkflow"))
    if not path.exists():
        message = f"the vkflow binary {path} is not built"
        if in_ci():
            pytest.fail(message)
        pytest.skip(message)
    return path


def random_checkpoint(path: Path) -> dict:
    torch.manual_seed(0)
    model = models.build_model({"arch": "raft_small"})
    state = model.state_dict()
    torch.save({"model": state, "step": 0}, path)
    return state


def test_export_writes_the_checkpoint_tensors_under_canonical_names(tmp_path):
    state = random_checkpoint(tmp_path / "ckpt.pt")
    assert export.main([str(tmp_path / "ckpt.pt"), "-o", str(tmp_path / "w.safetensors")]) == 0
    from weights import convert

    tensors, metadata = convert.read_safetensors(str(tmp_path / "w.safetensors"))
    assert metadata["format"] == "vkflow-raft" and metadata["arch"] == "small"
    assert set(tensors) == {k for k in state if not k.endswith("num_batches_tracked")}
    for name, array in tensors.items():
        assert np.array_equal(array, state[name].numpy()), name
    # And it loads back into the trainer's estimator as the same network.
    reloaded = models.build_model(
        {"arch": "raft_small", "init": {"safetensors": str(tmp_path / "w.safetensors")}}
    )
    for name, value in reloaded.state_dict().items():
        assert torch.equal(value, state[name]), name


def test_export_reports_a_bad_checkpoint(tmp_path):
    (tmp_path / "bad.pt").write_bytes(b"not a checkpoint")
    assert export.main([str(tmp_path / "bad.pt"), "-o", str(tmp_path / "w.safetensors")]) == 2


def test_vkflow_flow_with_exported_weights_matches_torchvision(tmp_path):
    binary = vkflow_binary()
    official = require_shared("weights/raft-small.pth")
    chairs = require_shared("data/chairs")
    # A real training checkpoint: two fine-tuning steps from the official weights.
    cfg = load_config(
        None,
        [
            "name=export",
            f"output={tmp_path / 'run'}",
            "threads=1",
            "device=cpu",
            f'model={{"arch": "raft_small", "init": {{"authors": "{official}"}}}}',
            f'data.mixture=[{{"dataset": "chairs", "root": "{chairs}"}}]',
            "data.crop=[128, 128]",
            "data.num_workers=0",
            "optim.steps=2",
            "optim.batch_size=1",
            "optim.lr=1e-5",
            "loss.iters=2",
            "validation.sets=[]",
        ],
    )
    train(cfg)
    weights = tmp_path / "w.safetensors"
    assert export.main([str(tmp_path / "run" / "final.pt"), "-o", str(weights)]) == 0

    img1, img2 = chairs / "0000001-img0.ppm", chairs / "0000001-img1.ppm"
    iters = 12
    out = tmp_path / "out.flo"
    result = subprocess.run(
        [
            str(binary),
            "flow",
            str(img1),
            str(img2),
            "-o",
            str(out),
            "--weights",
            str(weights),
            "--iters",
            str(iters),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    engine = flow_io.read_flo(out)

    model = models.build_model(
        {"arch": "raft_small", "init": {"checkpoint": str(tmp_path / "run" / "final.pt")}}
    ).eval()

    def to_tensor(p):
        image = flow_io.read_image(p).astype(np.float32) / 255
        return torch.from_numpy(image).permute(2, 0, 1)[None]

    reference = (
        models.estimate(model, to_tensor(img1), to_tensor(img2), iters)[0].permute(1, 2, 0).numpy()
    )
    assert engine.shape == reference.shape
    epe = float(np.linalg.norm(engine - reference, axis=2).mean())
    # The engine must reproduce torchvision within 0.01 px EPE with the same weights
    # (the project's accuracy requirement for the Vulkan path).
    print(
        f"vkflow vs torchvision: mean EPE {epe:.5f} px, "
        f"max {float(np.linalg.norm(engine - reference, axis=2).max()):.4f} px"
    )
    assert epe < 0.01, epe
