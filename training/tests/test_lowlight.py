import math

import pytest
import torch

from training import lowlight
from training.losses import brightness_loss


def only(**parts) -> lowlight.LowLightConfig:
    """A degrader config with every piece off except those given."""
    off = {
        "noise": {"prob": 0.0},
        "blur": {"prob": 0.0},
        "cow": {"prob": 0.0},
        "darken": {"prob": 0.0},
    }
    off.update(parts)
    return lowlight.LowLightConfig.from_dict({**off, "linearize": False})


def test_noise_variance_matches_a_x_plus_b_on_flat_images():
    gen = torch.Generator().manual_seed(1)
    a, b = torch.tensor([1e-2]), torch.tensor([4e-4])
    count = 3 * 256 * 256
    for x in (0.05, 0.2, 0.5, 0.8):
        flat = torch.full((1, 3, 256, 256), x)
        noisy = lowlight.add_heteroscedastic_noise(flat, a, b, gen, clip=False)
        expected = float(a * x + b)
        measured = float((noisy - x).pow(2).mean())  # the mean is known: x
        # The variance estimate of n Gaussian draws has relative std sqrt(2/n) (0.3 % here);
        # 5 of those bound a false failure at ~1e-6.
        assert abs(measured / expected - 1) < 5 * math.sqrt(2 / count), (x, measured, expected)
        assert abs(float(noisy.mean()) - x) < 5 * math.sqrt(expected / count)


def test_noise_parameters_follow_the_calibrated_law():
    gen = torch.Generator().manual_seed(2)
    cfg = lowlight.NoiseConfig()
    a, b = lowlight.sample_noise_params(20000, cfg, gen)
    assert float(a.min()) >= 1e-4 * (1 - 1e-6) and float(a.max()) <= 1.2e-2 * (1 + 1e-6)
    residual = b.log() - (2.18 * a.log() + 1.20)
    # 20000 draws: the mean and std of N(0, 0.26²) are known to within ~0.01.
    assert abs(float(residual.mean())) < 0.01
    assert abs(float(residual.std()) - 0.26) < 0.01


def test_both_frames_share_a_b_but_not_the_draws():
    # Wide (a, b) ranges: across pairs the variance changes by orders of magnitude, within a
    # pair the two frames agree, and their noise fields are uncorrelated.
    cfg = only(noise={"prob": 1.0, "clip": False})
    degrader = lowlight.LowLightDegrader(cfg)
    flat = torch.full((6, 3, 128, 128), 0.4)
    dark1, dark2 = degrader(flat, flat.clone(), torch.Generator().manual_seed(3))
    n1, n2 = (dark1 - 0.4).flatten(1), (dark2 - 0.4).flatten(1)
    var1, var2 = n1.pow(2).mean(1), n2.pow(2).mean(1)
    count = n1.shape[1]
    tolerance = 6 * math.sqrt(2 / count)  # relative std of each estimate, two of them
    assert torch.all((var1 / var2 - 1).abs() < 2 * tolerance), (var1, var2)
    assert float(var1.max() / var1.min()) > 3, "pairs should draw different (a, b)"
    corr = (n1 * n2).mean(1) / (var1 * var2).sqrt()
    assert torch.all(corr.abs() < 5 / math.sqrt(count)), corr


def test_noise_is_applied_with_its_probability():
    cfg = only(noise={"prob": 0.5})
    flat = torch.full((400, 3, 8, 8), 0.5)
    dark1, _ = lowlight.LowLightDegrader(cfg)(flat, flat, torch.Generator().manual_seed(4))
    noisy = ((dark1 - flat).abs().flatten(1).max(1).values > 0).float().mean()
    assert abs(float(noisy) - 0.5) < 0.1  # 400 Bernoulli(0.5) draws: std 0.025


@pytest.mark.parametrize("size", [3, 7, 11, 17])
def test_psf_sums_to_one_is_centred_and_not_a_delta(size):
    gen = torch.Generator().manual_seed(size)
    for intensity in (0.05, 0.3, 0.7, 1.0):
        psf = lowlight.trajectory_psf(size, intensity, gen)
        assert psf.shape == (size, size)
        assert abs(float(psf.sum()) - 1) < 1e-5
        assert float(psf.min()) >= 0
        assert float(psf.max()) < 0.9, "a PSF with intensity > 0 must spread its mass"
        grid = torch.arange(size, dtype=torch.float32) - (size - 1) / 2
        centroid = (float((psf.sum(0) * grid).sum()), float((psf.sum(1) * grid).sum()))
        assert max(abs(c) for c in centroid) < 1e-4, "an off-centre PSF would shift the image"


def test_sampled_psfs_all_sum_to_one():
    psfs = lowlight.sample_psfs(32, lowlight.BlurConfig(), torch.Generator().manual_seed(5))
    assert torch.allclose(psfs.sum(dim=(1, 2)), torch.ones(32), atol=1e-5)
    assert float(psfs.flatten(1).max(1).values.max()) < 0.9


def test_blur_leaves_the_gt_flow_valid():
    # Frame 2 is frame 1 moved by (u, v). Blurring both with one centred PSF commutes with
    # the translation, so blurred frame 2 is still blurred frame 1 moved by the same (u, v).
    gen = torch.Generator().manual_seed(6)
    img1 = torch.rand(1, 3, 64, 64, generator=gen)
    u, v = 3, -2
    img2 = torch.roll(img1, shifts=(v, u), dims=(2, 3))
    psf = lowlight.trajectory_psf(9, 0.8, gen)[None]
    blurred1, blurred2 = lowlight.blur_images(img1, psf), lowlight.blur_images(img2, psf)
    interior = (slice(None), slice(None), slice(12, -12), slice(12, -12))  # away from padding
    moved = torch.roll(blurred1, shifts=(v, u), dims=(2, 3))
    assert torch.allclose(moved[interior], blurred2[interior], atol=1e-5)
    assert float((blurred1 - img1)[interior].abs().mean()) > 0.01, "the blur must change the image"


def test_degrader_blurs_both_frames_with_one_kernel():
    cfg = only(blur={"prob": 1.0})
    gen = torch.Generator().manual_seed(7)
    img = torch.rand(2, 3, 48, 48, generator=gen)
    out1, out2 = lowlight.LowLightDegrader(cfg)(img, img.clone(), gen)
    assert torch.allclose(out1, out2, atol=1e-6)
    assert float((out1 - img).abs().mean()) > 0.01


@pytest.mark.parametrize("shape", [(64, 64), (96, 160), (192, 256)])
def test_cow_mask_on_fraction_equals_the_drawn_proportion(shape):
    cfg = lowlight.CowMaskConfig()
    masks, fractions = lowlight.cow_masks(24, *shape, cfg, torch.Generator().manual_seed(8))
    on = masks.float().mean(dim=(1, 2, 3))
    assert torch.all((on - fractions).abs() <= 0.02), (on, fractions)
    assert float(fractions.min()) >= 0.4 and float(fractions.max()) <= 0.7
    # Not trivial: the masks differ from each other and are spatially smooth blobs.
    assert float((masks[0] != masks[1]).float().mean()) > 0.1


def test_cow_mask_gaussian_threshold_is_close_without_exact_mode():
    cfg = lowlight.CowMaskConfig(sigma_range=(0.02, 0.03), exact_fraction=False)
    masks, fractions = lowlight.cow_masks(16, 256, 256, cfg, torch.Generator().manual_seed(9))
    on = masks.float().mean(dim=(1, 2, 3))
    # Small sigma: many independent cells, so the Gaussian quantile lands near p.
    assert torch.all((on - fractions).abs() < 0.06), (on, fractions)


def test_brightened_region_follows_the_flag_and_is_shared_by_both_frames():
    flat = torch.full((4, 3, 64, 80), 0.2)
    regions = {}
    for flag in (1.0, 0.0):
        cfg = only(cow={"prob": 1.0, "bright_true_prob": flag})
        out1, out2 = lowlight.LowLightDegrader(cfg)(
            flat, flat.clone(), torch.Generator().manual_seed(10)
        )
        bright1, bright2 = (out1 > 0.2 + 1e-6), (out2 > 0.2 + 1e-6)
        assert torch.equal(bright1, bright2), "one mask for both frames"
        assert torch.all((out1 < 0.2 - 1e-6) == 0), "nothing is darkened"
        regions[flag] = bright1[:, 0]
        fraction = bright1[:, 0].float().mean(dim=(1, 2))
        # flag 1 brightens the mask (p in 0.4..0.7), flag 0 its complement (0.3..0.6).
        low, high = (0.4, 0.7) if flag else (0.3, 0.6)
        assert torch.all((fraction >= low - 0.02) & (fraction <= high + 0.02)), fraction
    # Same seed, opposite flag: exactly the complementary region.
    assert torch.equal(regions[1.0], ~regions[0.0])


def test_degrader_keeps_range_shape_and_is_reproducible():
    cfg = lowlight.LowLightConfig.from_dict({"darken": {"prob": 1.0}})
    img = torch.rand(3, 3, 40, 56, generator=torch.Generator().manual_seed(11))
    a = lowlight.LowLightDegrader(cfg)(img, img, torch.Generator().manual_seed(12))
    b = lowlight.LowLightDegrader(cfg)(img, img, torch.Generator().manual_seed(12))
    for x, y in zip(a, b):
        assert x.shape == img.shape and torch.equal(x, y)
        assert float(x.min()) >= 0 and float(x.max()) <= 1


def test_brightness_loss_is_zero_for_identical_passes_and_positive_otherwise():
    flow = torch.randn(2, 2, 16, 16)
    assert float(brightness_loss(flow, flow.clone())) == 0.0
    other = flow + torch.tensor([3.0, 4.0]).view(1, 2, 1, 1)
    assert float(brightness_loss(flow, other)) == pytest.approx(25.0)  # |(3, 4)|² per pixel


def test_brightness_loss_gradient_reaches_every_trainable_parameter():
    from torchvision.models.optical_flow import raft_small

    torch.manual_seed(0)
    model = raft_small(weights=None).train()
    gen = torch.Generator().manual_seed(13)
    img1 = torch.rand(1, 3, 128, 128, generator=gen)
    img2 = torch.roll(img1, shifts=(2, 3), dims=(2, 3))
    dark1, dark2 = lowlight.LowLightDegrader(
        lowlight.LowLightConfig.from_dict({"noise": {"prob": 1.0}, "blur": {"prob": 1.0}})
    )(img1, img2, gen)
    flows = model(torch.cat([img1, dark1]) * 2 - 1, torch.cat([img2, dark2]) * 2 - 1, 2)
    loss = brightness_loss(flows[-1][:1], flows[-1][1:])
    assert float(loss) > 0
    loss.backward()
    starved = [
        name
        for name, p in model.named_parameters()
        if p.requires_grad and (p.grad is None or float(p.grad.abs().max()) == 0)
    ]
    assert not starved, starved
