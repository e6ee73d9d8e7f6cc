"""The paper's low-light framework (section III-B) on batched tensors.

Images are B×3×H×W float in [0, 1]. Every piece works on its own and takes an explicit
``torch.Generator`` so that draws are reproducible; ``LowLightDegrader`` chains them into
the second training pass:

    sRGB → linear → [darken by k] → local brightness (cow mask) → motion blur
         → heteroscedastic noise N(x, a·x + b) → [re-amplify by 1/k] → sRGB

Defaults follow docs/ARCHITECTURE.md §6; all are fields of ``LowLightConfig``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import torch
import torch.nn.functional as F


def uniform(
    n: int, low: float, high: float, generator: torch.Generator, device=None
) -> torch.Tensor:
    return low + (high - low) * torch.rand(n, generator=generator, device=device)


def srgb_to_linear(img: torch.Tensor) -> torch.Tensor:
    img = img.clamp(0, 1)
    return torch.where(img <= 0.04045, img / 12.92, ((img + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(img: torch.Tensor) -> torch.Tensor:
    img = img.clamp(0, 1)
    return torch.where(
        img <= 0.0031308, img * 12.92, 1.055 * img.clamp(min=0.0031308) ** (1 / 2.4) - 0.055
    )


# --- heteroscedastic noise ------------------------------------------------------------


@dataclass
class NoiseConfig:
    prob: float = 0.5
    log_a_range: tuple[float, float] = (math.log(1e-4), math.log(1.2e-2))
    # log b = slope·log a + intercept + N(0, sigma²): calibrated sensor ranges.
    log_b_slope: float = 2.18
    log_b_intercept: float = 1.20
    log_b_sigma: float = 0.26
    clip: bool = True


def sample_noise_params(
    n: int, cfg: NoiseConfig, generator: torch.Generator, device=None
) -> tuple[torch.Tensor, torch.Tensor]:
    """(a, b) per sample: a·x + b is the variance at linear intensity x."""
    log_a = uniform(n, *cfg.log_a_range, generator, device)
    log_b = (
        cfg.log_b_slope * log_a
        + cfg.log_b_intercept
        + cfg.log_b_sigma * torch.randn(n, generator=generator, device=device)
    )
    return log_a.exp(), log_b.exp()


def add_heteroscedastic_noise(
    img: torch.Tensor,
    a: torch.Tensor,
    b: torch.Tensor,
    generator: torch.Generator,
    clip: bool = True,
) -> torch.Tensor:
    """I ~ N(x, a·x + b), independent per pixel and channel; a, b have one entry per image."""
    shape = (-1,) + (1,) * (img.dim() - 1)
    variance = (a.view(shape) * img + b.view(shape)).clamp(min=0)
    noisy = img + variance.sqrt() * torch.randn(
        img.shape, generator=generator, device=img.device, dtype=img.dtype
    )
    return noisy.clamp(0, 1) if clip else noisy


# --- motion blur ----------------------------------------------------------------------


@dataclass
class BlurConfig:
    prob: float = 0.6
    kernel_sizes: tuple[int, ...] = (7, 9, 11, 13, 15, 17)
    intensity_range: tuple[float, float] = (0.1, 1.0)
    same_kernel: bool = True  # one PSF for both frames
    trajectory_points: int = 64


def trajectory_psf(
    size: int, intensity: float, generator: torch.Generator, points: int = 64
) -> torch.Tensor:
    """A random camera-shake trajectory rasterised into a size×size PSF that sums to 1.

    A particle moves with a velocity that turns by Gaussian angles whose spread grows with
    ``intensity`` (0: a straight line, 1: a tangled path) and jerks now and then. The path
    is scaled so its longer extent is ``max(1, intensity·(size−1))`` pixels and centred on
    its mean (shrunk if needed to fit the kernel around it), so convolving with the PSF does
    not shift the image and the GT flow stays valid.
    """
    if size % 2 == 0 or size < 3:
        raise ValueError("PSF size must be odd and >= 3")
    angle = float(torch.rand(1, generator=generator)) * 2 * math.pi
    turn_sigma = 0.05 + 0.6 * intensity
    jerk_prob = 0.1 * intensity
    position = torch.zeros(points, 2, dtype=torch.float64)
    for t in range(1, points):
        angle += turn_sigma * float(torch.randn(1, generator=generator))
        if float(torch.rand(1, generator=generator)) < jerk_prob:
            angle += math.pi * (float(torch.rand(1, generator=generator)) - 0.5)
        position[t] = position[t - 1] + torch.tensor(
            [math.cos(angle), math.sin(angle)], dtype=torch.float64
        )
    position -= position.mean(dim=0)
    extent = float((position.max(dim=0).values - position.min(dim=0).values).max().clamp(min=1e-9))
    reach = float(position.abs().max().clamp(min=1e-9))
    # Scale to the wanted extent, but keep every sample within the kernel around the mean:
    # bilinear splatting then preserves the centroid exactly.
    position *= min(max(1.0, intensity * (size - 1)) / extent, (size - 1) / 2 / reach)
    centred = position + (size - 1) / 2
    psf = torch.zeros(size, size, dtype=torch.float64)
    # Bilinear splat of each trajectory sample.
    for x, y in centred.tolist():
        x0, y0 = math.floor(x), math.floor(y)
        fx, fy = x - x0, y - y0
        for dy, wy in ((0, 1 - fy), (1, fy)):
            for dx, wx in ((0, 1 - fx), (1, fx)):
                if 0 <= y0 + dy < size and 0 <= x0 + dx < size:
                    psf[y0 + dy, x0 + dx] += wx * wy
    return (psf / psf.sum()).float()


def blur_images(img: torch.Tensor, psfs: torch.Tensor) -> torch.Tensor:
    """'Same' convolution of each image (B×C×H×W) with its PSF (B×k×k), reflect padding."""
    batch, channels, height, width = img.shape
    k = psfs.shape[-1]
    weight = psfs.to(img).flip(-1, -2).repeat_interleave(channels, dim=0).unsqueeze(1)
    padded = F.pad(img.reshape(1, batch * channels, height, width), [k // 2] * 4, mode="reflect")
    return F.conv2d(padded, weight, groups=batch * channels).reshape(batch, channels, height, width)


def pad_psf(psf: torch.Tensor, size: int) -> torch.Tensor:
    pad = (size - psf.shape[-1]) // 2
    return F.pad(psf, [pad] * 4)


def sample_psfs(n: int, cfg: BlurConfig, generator: torch.Generator) -> torch.Tensor:
    """n PSFs zero-padded to the largest configured size (n×k×k)."""
    size = max(cfg.kernel_sizes)
    psfs = []
    for _ in range(n):
        k = cfg.kernel_sizes[int(torch.randint(len(cfg.kernel_sizes), (1,), generator=generator))]
        intensity = float(uniform(1, *cfg.intensity_range, generator))
        psfs.append(pad_psf(trajectory_psf(k, intensity, generator, cfg.trajectory_points), size))
    return torch.stack(psfs)


# --- local brightness (cow mask) ------------------------------------------------------


@dataclass
class CowMaskConfig:
    prob: float = 1.0
    fraction_range: tuple[float, float] = (0.4, 0.7)
    # Smoothing sigma, log-uniform, as a fraction of the crop's shorter side.
    sigma_range: tuple[float, float] = (0.02, 0.15)
    gain_range: tuple[float, float] = (1.5, 4.0)  # linear-light brightening factor
    bright_true_prob: float = 0.5  # brighten the mask (else its complement)
    exact_fraction: bool = True


def cow_masks(
    n: int, height: int, width: int, cfg: CowMaskConfig, generator: torch.Generator, device=None
) -> tuple[torch.Tensor, torch.Tensor]:
    """n boolean masks (n×1×H×W) and their drawn on-fractions p ~ U(fraction_range).

    White noise is smoothed by a Gaussian (in the Fourier domain, periodic), standardised
    and thresholded at the Gaussian quantile sqrt(2)·erfinv(1 − 2p). A smooth field has
    few independent cells, so its empirical distribution strays from the Gaussian; with
    ``exact_fraction`` the threshold is instead the field's own (1 − p) quantile, which
    makes exactly a fraction p of the pixels true.
    """
    fractions = uniform(n, *cfg.fraction_range, generator, device)
    log_lo, log_hi = math.log(cfg.sigma_range[0]), math.log(cfg.sigma_range[1])
    sigmas = uniform(n, log_lo, log_hi, generator, device).exp() * min(height, width)
    noise = torch.randn(n, height, width, generator=generator, device=device)
    fy = torch.fft.fftfreq(height, device=device).view(1, -1, 1)
    fx = torch.fft.rfftfreq(width, device=device).view(1, 1, -1)
    transfer = torch.exp(-2 * math.pi**2 * sigmas.view(-1, 1, 1) ** 2 * (fx**2 + fy**2))
    field = torch.fft.irfft2(torch.fft.rfft2(noise) * transfer, s=(height, width))
    flat = field.reshape(n, -1)
    flat = (flat - flat.mean(dim=1, keepdim=True)) / flat.std(dim=1, keepdim=True).clamp(min=1e-12)
    if cfg.exact_fraction:
        count = flat.shape[1]
        on = (fractions * count).round().long().clamp(1, count - 1)
        sorted_desc = flat.sort(dim=1, descending=True).values
        threshold = sorted_desc.gather(1, (on - 1).view(-1, 1))
        masks = flat >= threshold
    else:
        threshold = math.sqrt(2) * torch.erfinv(1 - 2 * fractions)
        masks = flat > threshold.view(-1, 1)
    return masks.view(n, 1, height, width), fractions


def brighten(img: torch.Tensor, region: torch.Tensor, gain: torch.Tensor) -> torch.Tensor:
    """Multiply the region (B×1×H×W bool) by the per-image gain, in linear light."""
    factor = 1 + (gain.view(-1, 1, 1, 1) - 1) * region.to(img.dtype)
    return (img * factor).clamp(0, 1)


# --- the chain ------------------------------------------------------------------------


@dataclass
class DarkenConfig:
    prob: float = 0.0  # off by default: the paper degrades without a global exposure change
    k_range: tuple[float, float] = (0.1, 1.0)  # log-uniform
    reamplify: bool = True


@dataclass
class LowLightConfig:
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    blur: BlurConfig = field(default_factory=BlurConfig)
    cow: CowMaskConfig = field(default_factory=CowMaskConfig)
    darken: DarkenConfig = field(default_factory=DarkenConfig)
    linearize: bool = True  # apply the degradations in linear light
    weight: float = 1.0  # λ of L_b
    supervise: str = "both"  # which pass L_s supervises: both | clean | degraded
    stop_grad_clean: bool = False  # treat E(I) as a constant target in L_b

    @staticmethod
    def from_dict(values: dict | None) -> "LowLightConfig":
        values = dict(values or {})
        parts = {
            "noise": NoiseConfig,
            "blur": BlurConfig,
            "cow": CowMaskConfig,
            "darken": DarkenConfig,
        }
        kwargs = {}
        for key, value in values.items():
            if key in parts:
                sub = {k: tuple(v) if isinstance(v, list) else v for k, v in value.items()}
                kwargs[key] = parts[key](**sub)
            elif key not in ("enabled", "every"):  # read by the trainer
                kwargs[key] = value
        cfg = LowLightConfig(**kwargs)
        if cfg.supervise not in ("both", "clean", "degraded"):
            raise ValueError(
                f"lowlight.supervise must be both, clean or degraded, not {cfg.supervise!r}"
            )
        return cfg

    def to_dict(self) -> dict:
        return asdict(self)


class LowLightDegrader:
    """Makes the second pass I′ from a batch of pairs; spatial layout is unchanged."""

    def __init__(self, cfg: LowLightConfig | None = None):
        self.cfg = cfg or LowLightConfig()

    def __call__(
        self, img1: torch.Tensor, img2: torch.Tensor, generator: torch.Generator
    ) -> tuple[torch.Tensor, torch.Tensor]:
        cfg = self.cfg
        n, _, height, width = img1.shape
        device = img1.device

        def chance(p: float) -> torch.Tensor:
            return torch.rand(n, generator=generator) < p

        # Frames are stacked along the batch so that shared draws apply to both.
        pair = torch.cat([img1, img2], dim=0).float()
        if cfg.linearize:
            pair = srgb_to_linear(pair)

        dark = chance(cfg.darken.prob)
        k = torch.exp(
            uniform(n, math.log(cfg.darken.k_range[0]), math.log(cfg.darken.k_range[1]), generator)
        )
        k = torch.where(dark, k, torch.ones_like(k)).to(device)
        pair = pair * k.repeat(2).view(-1, 1, 1, 1)

        lit = chance(cfg.cow.prob).to(device)
        masks, _ = cow_masks(n, height, width, cfg.cow, generator)
        true_region = chance(cfg.cow.bright_true_prob).to(device).view(-1, 1, 1, 1)
        region = torch.where(true_region, masks.to(device), ~masks.to(device)) & lit.view(
            -1, 1, 1, 1
        )
        gain = uniform(n, *cfg.cow.gain_range, generator).to(device)
        pair = brighten(pair, region.repeat(2, 1, 1, 1), gain.repeat(2))

        blurred = chance(cfg.blur.prob)
        if bool(blurred.any()):
            psfs = sample_psfs(n, cfg.blur, generator)
            if cfg.blur.same_kernel:
                psfs = psfs.repeat(2, 1, 1)
            else:
                psfs = torch.cat([psfs, sample_psfs(n, cfg.blur, generator)])
            mask2 = blurred.repeat(2).to(device).view(-1, 1, 1, 1)
            pair = torch.where(mask2, blur_images(pair, psfs.to(device)), pair)

        noisy = chance(cfg.noise.prob).to(device)
        a, b = sample_noise_params(n, cfg.noise, generator)
        noised = add_heteroscedastic_noise(
            pair,
            a.repeat(2).to(device),
            b.repeat(2).to(device),
            _draw_generator(generator, device),
            cfg.noise.clip,
        )
        pair = torch.where(noisy.repeat(2).view(-1, 1, 1, 1), noised, pair)

        if cfg.darken.reamplify:
            pair = (pair / k.repeat(2).view(-1, 1, 1, 1)).clamp(0, 1)
        if cfg.linearize:
            pair = linear_to_srgb(pair)
        pair = pair.to(img1.dtype)
        return pair[:n], pair[n:]


def _draw_generator(generator: torch.Generator, device: torch.device) -> torch.Generator:
    """Per-pixel draws on an accelerator need a generator on that device, seeded from ours."""
    if device.type == "cpu":
        return generator
    seed = int(torch.randint(2**62, (1,), generator=generator))
    return torch.Generator(device=device).manual_seed(seed)
