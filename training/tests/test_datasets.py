import numpy as np
import pytest
import torch

from training import datasets, flow_io

from .conftest import require_shared


def check_sample(sample, sparse=False):
    assert sample["img1"].shape[0] == 3 and sample["img1"].shape == sample["img2"].shape
    assert sample["flow"].shape == (2,) + sample["img1"].shape[1:]
    assert sample["valid"].shape == sample["img1"].shape[1:]
    assert 0 <= float(sample["img1"].min()) and float(sample["img1"].max()) <= 1
    assert torch.isfinite(sample["flow"]).all()
    fraction = float(sample["valid"].mean())
    assert (0.05 < fraction < 0.95) if sparse else fraction > 0.5


def test_flying_chairs_both_namings_on_shared_data():
    ds = datasets.FlyingChairs(require_shared("data/chairs"))
    assert len(ds) == 5
    check_sample(ds[0])
    tiny = datasets.FlyingChairs(require_shared("data/chairs_tiny"))
    assert len(tiny) == 1 and tiny[0]["img1"].shape[1:] == (50, 50)


def test_flying_chairs_split_file(tmp_path):
    data = tmp_path / "FlyingChairs_release" / "data"
    data.mkdir(parents=True)
    img = np.zeros((8, 8, 3), np.uint8)
    import cv2

    for i in range(1, 4):
        cv2.imwrite(str(data / f"{i:05d}_img1.ppm"), img)
        cv2.imwrite(str(data / f"{i:05d}_img2.ppm"), img)
        flow_io.write_flo(data / f"{i:05d}_flow.flo", np.full((8, 8, 2), i, np.float32))
    (tmp_path / "FlyingChairs_release" / "FlyingChairs_train_val.txt").write_text("1\n2\n1\n")
    train = datasets.FlyingChairs(tmp_path / "FlyingChairs_release")
    val = datasets.FlyingChairs(tmp_path / "FlyingChairs_release", split="validation")
    assert [float(s["flow"][0, 0, 0]) for s in train] == [1.0, 3.0]
    assert [float(s["flow"][0, 0, 0]) for s in val] == [2.0]


def test_sintel_on_shared_data():
    root = require_shared("data/sintel")
    ds = datasets.MpiSintel(root)
    assert len(ds) == 8  # alley_1 1→2, 2→3, 3→4 and cave_2 2→3, clean and final
    names = [(p1.parent.name, p1.name, p2.name) for p1, p2, _ in ds.entries[:4]]
    assert names[0] == ("alley_1", "frame_0001.png", "frame_0002.png")
    sample = ds[0]
    check_sample(sample)
    assert sample["img1"].shape[1:] == (436, 1024)


def test_kitti15_on_shared_data():
    ds = datasets.Kitti2015(require_shared("data/kitti15"))
    assert len(ds) == 1 and ds.sparse
    sample = ds[0]
    check_sample(sample, sparse=True)
    # KITTI valid flow is mostly positive horizontal motion for this forward-driving frame.
    valid = sample["valid"] > 0
    assert float(sample["flow"][0][valid].abs().mean()) > 1.0


def test_middlebury_on_shared_data():
    ds = datasets.Middlebury(require_shared("data/middlebury"))
    assert len(ds) == 4
    check_sample(ds[0])


def texture(height, width, seed):
    return np.random.default_rng(seed).integers(0, 256, (height, width, 3), dtype=np.uint8)


def test_flying_things_official_layout(tmp_path):
    import cv2

    for pass_name in ("frames_cleanpass", "frames_finalpass"):
        left = tmp_path / pass_name / "TRAIN" / "A" / "0000" / "left"
        left.mkdir(parents=True)
        for n in (6, 7, 8):
            cv2.imwrite(str(left / f"{n:04d}.png"), texture(16, 20, n))
    for direction, tag in (("into_future", "IntoFuture"), ("into_past", "IntoPast")):
        folder = tmp_path / "optical_flow" / "TRAIN" / "A" / "0000" / direction / "left"
        folder.mkdir(parents=True)
        for n in (6, 7, 8):
            flow = np.zeros((16, 20, 3), np.float32)
            flow[..., 0], flow[..., 1] = n, -1 if direction == "into_past" else 1
            flow_io.write_pfm(folder / f"OpticalFlow{tag}_{n:04d}_L.pfm", flow)
    ds = datasets.FlyingThings3D(tmp_path)
    # Per pass: future 6→7, 7→8 and past 7→6, 8→7.
    assert len(ds) == 8
    pairs = {
        (p1.parent.parent.parent.parent.parent.name, p1.stem, p2.stem) for p1, p2, _ in ds.entries
    }
    assert ("frames_cleanpass", "0006", "0007") in pairs and (
        "frames_finalpass",
        "0008",
        "0007",
    ) in pairs
    sample = ds[0]
    check_sample(sample)
    assert sample["flow"].shape == (2, 16, 20)


def test_hd1k_official_layout(tmp_path):
    import cv2

    images = tmp_path / "hd1k_input" / "image_2"
    flows = tmp_path / "hd1k_flow_gt" / "flow_occ"
    images.mkdir(parents=True)
    flows.mkdir(parents=True)
    for f in range(3):
        cv2.imwrite(str(images / f"000004_{f:04d}.png"), texture(12, 16, f))
    valid = np.zeros((12, 16), bool)
    valid[::2] = True
    for f in range(2):  # the last frame has no successor, hence no GT
        flow_io.write_kitti_png(
            flows / f"000004_{f:04d}.png", np.full((12, 16, 2), 1.5 + f, np.float32), valid
        )
    ds = datasets.Hd1k(tmp_path)
    assert len(ds) == 2 and ds.sparse
    assert ds.entries[1][1].name == "000004_0002.png"
    sample = ds[1]
    check_sample(sample, sparse=True)
    assert torch.allclose(sample["flow"][:, sample["valid"] > 0], torch.tensor(2.5))


def test_synwoodscape_layout_and_direction(tmp_path):
    import cv2

    (tmp_path / "rgb_images").mkdir()
    (tmp_path / "optical_flow").mkdir()
    for n in range(3):
        for cam in ("FV", "RV"):
            cv2.imwrite(str(tmp_path / "rgb_images" / f"{n:05d}_{cam}.png"), texture(10, 14, n))
    for n in range(2):
        flow_io.write_flo(
            tmp_path / "optical_flow" / f"{n:05d}_FV.flo", np.ones((10, 14, 2), np.float32)
        )
    forward = datasets.SynWoodScape(tmp_path)
    assert len(forward) == 2
    assert [p.name for p in forward.entries[0][:2]] == ["00000_FV.png", "00001_FV.png"]
    backward = datasets.SynWoodScape(tmp_path, backward=True)
    assert [p.name for p in backward.entries[0][:2]] == ["00001_FV.png", "00000_FV.png"]
    assert len(datasets.SynWoodScape(tmp_path, cameras=("RV",))) == 0
    check_sample(forward[0])


def test_flow_formats_round_trip(tmp_path):
    flow = np.random.default_rng(0).normal(0, 20, (7, 9, 2)).astype(np.float32)
    flow_io.write_flo(tmp_path / "a.flo", flow)
    assert np.array_equal(flow_io.read_flo(tmp_path / "a.flo"), flow)
    valid = np.random.default_rng(1).random((7, 9)) > 0.5
    flow_io.write_kitti_png(tmp_path / "a.png", flow, valid)
    back, back_valid = flow_io.read_kitti_png(tmp_path / "a.png")
    assert np.array_equal(back_valid, valid)
    assert np.abs(back - flow).max() <= 0.5 / 64 + 1e-6  # 1/64 px quantisation, rounded to nearest
    flow_io.write_pfm(tmp_path / "a.pfm", np.dstack([flow, np.zeros((7, 9))]))
    assert np.array_equal(flow_io.read_pfm_flow(tmp_path / "a.pfm"), flow)
    with pytest.raises(ValueError):
        flow_io.read_flo(tmp_path / "a.png")


class Constant(torch.utils.data.Dataset):
    def __init__(self, value, size):
        self.value, self.size = value, size

    def __len__(self):
        return self.size

    def __getitem__(self, key):
        return self.value


def test_mixture_sampler_draws_the_papers_proportions():
    weights = [0.67, 0.12, 0.13, 0.08]  # S T K H
    mixture = datasets.Mixture(
        [Constant(k, size) for k, size in enumerate([40, 7, 200, 3])], weights
    )
    sampler = datasets.MixtureSampler(mixture, samples_per_epoch=40000, seed=1)
    which = np.array([mixture[i] for i in sampler])
    freq = np.bincount(which, minlength=4) / which.size
    # 40000 draws: std of each frequency <= 0.0025; 0.01 is 4 of them.
    assert np.allclose(freq, weights, atol=0.01), freq
    # Dataset sizes do not change the proportions, and ranks split one sequence.
    ranks = [
        list(datasets.MixtureSampler(mixture, 100, seed=1, rank=r, world_size=2)) for r in (0, 1)
    ]
    whole = list(datasets.MixtureSampler(mixture, 100, seed=1))
    assert ranks[0] == whole[0::2] and ranks[1] == whole[1::2]


def test_step_batch_sampler_is_a_function_of_the_step():
    mixture = datasets.Mixture([Constant(0, 10), Constant(1, 10)], [0.65, 0.35])
    full = list(datasets.StepBatchSampler(mixture, 3, 0, 20, seed=4))
    tail = list(datasets.StepBatchSampler(mixture, 3, 12, 20, seed=4))
    assert tail == full[12:]
    draws = [d for batch in full for _, d in batch]
    assert len(set(draws)) == len(draws), "every draw gets its own augmentation seed"
    rank1 = list(datasets.StepBatchSampler(mixture, 3, 0, 20, seed=4, rank=1, world_size=2))
    rank0 = list(datasets.StepBatchSampler(mixture, 3, 0, 20, seed=4, rank=0, world_size=2))
    assert not set(d for b in rank0 for _, d in b) & set(d for b in rank1 for _, d in b)
