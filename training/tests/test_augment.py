import numpy as np
import pytest
import torch
import torch.nn.functional as F

from training import augment, datasets


def warp_back(img2: np.ndarray, flow: np.ndarray) -> np.ndarray:
    """img2 sampled at x + flow(x): equals img1 wherever the flow is right."""
    h, w = flow.shape[:2]
    ys, xs = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    grid = np.stack(
        [(xs + flow[..., 0]) / (w - 1) * 2 - 1, (ys + flow[..., 1]) / (h - 1) * 2 - 1], axis=-1
    )
    src = torch.from_numpy(np.ascontiguousarray(img2)).permute(2, 0, 1)[None].float()
    out = F.grid_sample(src, torch.from_numpy(grid)[None].float(), align_corners=True)
    return out[0].permute(1, 2, 0).numpy()


def shifted_pair(seed: int, shift=(5, -3), size=(160, 200)):
    ds = datasets.GeneratedShifts(count=1, size=size, max_shift=0, blur_sigma=3.0, seed=seed)
    sample = ds.load(0)
    u, v = shift
    sample["img2"] = np.roll(sample["img1"], shift=(v, u), axis=(0, 1))
    sample["flow"][:] = (u, v)
    return sample


def interior_error(out, margin=12):
    warped = warp_back(out["img2"], out["flow"])
    diff = np.abs(warped - out["img1"])[margin:-margin, margin:-margin]
    valid = out["valid"][margin:-margin, margin:-margin]
    return float(diff[valid].mean())


@pytest.mark.parametrize("seed", range(6))
def test_spatial_augmentation_transforms_the_flow_with_the_images(seed):
    # Scale, stretch, flips and crop move pixels; warping frame 2 back with the augmented
    # flow must still reproduce frame 1. Photometric changes are off so images compare.
    spatial = augment.SpatialConfig(
        crop=(96, 128),
        photometric=False,
        resize_prob=1.0,
        stretch_prob=1.0,
        hflip_prob=0.5,
        vflip_prob=0.5,
    )
    aug = augment.FlowAugmentor(spatial)
    out = aug(shifted_pair(seed), np.random.default_rng(seed))
    assert out["img1"].shape == (96, 128, 3) and out["flow"].shape == (96, 128, 2)
    error = interior_error(out)
    # Bilinear resampling of a smooth texture leaves ~0.01 residue; a flow that was not
    # transformed (zero flow here) leaves > 0.05.
    assert error < 0.02, error
    assert interior_error({**out, "flow": np.zeros_like(out["flow"])}) > 0.05


@pytest.mark.parametrize("seed", range(4))
def test_sparse_augmentation_keeps_valid_flow_consistent(seed):
    sample = shifted_pair(seed)
    rng = np.random.default_rng(100 + seed)
    sample["valid"] = rng.random(sample["valid"].shape) < 0.3
    sample["flow"][~sample["valid"]] = 0
    aug = augment.augmentor_for(sparse=True, crop=(96, 128), photometric=False, resize_prob=1.0)
    out = aug(sample, np.random.default_rng(seed))
    fraction = float(out["valid"].mean())
    assert 0.05 < fraction < 0.5  # holes stay holes, no interpolation across them
    assert interior_error(out) < 0.03
    assert np.all(out["flow"][~out["valid"]] == 0)


def test_flip_negates_the_matching_flow_component():
    aug = augment.FlowAugmentor(augment.SpatialConfig(hflip_prob=1.0, vflip_prob=1.0))
    flow = np.zeros((4, 4, 2), np.float32)
    flow[..., 0], flow[..., 1] = 2.0, 3.0
    img = np.zeros((4, 4, 3), np.float32)
    _, _, flipped, _ = aug.flip(img, img, flow, np.ones((4, 4), bool), np.random.default_rng(0))
    assert np.all(flipped[..., 0] == -2.0) and np.all(flipped[..., 1] == -3.0)


def test_photometric_jitter_is_symmetric_or_asymmetric_as_configured():
    img = np.random.default_rng(0).random((32, 32, 3)).astype(np.float32)
    same = augment.FlowAugmentor(jitter=augment.JitterConfig(asymmetric_prob=0.0))
    differ = augment.FlowAugmentor(jitter=augment.JitterConfig(asymmetric_prob=1.0))
    a1, a2 = same.photometric(img, img.copy(), np.random.default_rng(1))
    b1, b2 = differ.photometric(img, img.copy(), np.random.default_rng(1))
    assert np.allclose(a1, a2, atol=1e-6), "symmetric jitter: one draw for both frames"
    assert np.abs(b1 - b2).mean() > 1e-3, "asymmetric jitter: a draw per frame"
    assert np.abs(a1 - img).mean() > 1e-3
    assert 0 <= a1.min() and a1.max() <= 1


def test_eraser_fills_boxes_of_frame_two_with_its_mean():
    aug = augment.FlowAugmentor(augment.SpatialConfig(eraser_prob=1.0))
    img = np.random.default_rng(0).random((200, 200, 3)).astype(np.float32)
    erased = aug.eraser(img, np.random.default_rng(2))
    changed = np.any(erased != img, axis=2)
    assert 50 * 50 * 0.2 <= changed.sum() <= 2 * 100 * 100
    assert np.allclose(erased[changed], img.reshape(-1, 3).mean(0), atol=1e-6)


def test_dataset_transform_is_deterministic_per_draw():
    aug = augment.augmentor_for(sparse=False, crop=(48, 48))
    ds = datasets.GeneratedShifts(count=2, size=(64, 64), transform=aug, seed=3)
    assert torch.equal(ds[(1, 5)]["img1"], ds[(1, 5)]["img1"])
    assert not torch.equal(ds[(1, 5)]["img1"], ds[(1, 6)]["img1"])
