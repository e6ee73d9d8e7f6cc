"""RAFT's training augmentations on numpy samples, with the flow transformed to match.

Photometric jitter (the same for both frames, or independent per frame with probability
``asymmetric_prob`` = 0.2), an eraser on frame 2, random scale with stretch, flips and a
random crop. ``SparseFlowAugmentor`` resizes valid-masked flow (KITTI, HD1K) by moving
each valid sample to its new pixel instead of interpolating across holes.
All randomness comes from the numpy Generator passed in.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass
class JitterConfig:
    brightness: float = 0.4
    contrast: float = 0.4
    saturation: float = 0.4
    hue: float = 0.5 / np.pi  # fraction of the colour circle
    asymmetric_prob: float = 0.2


def _grey(img: np.ndarray) -> np.ndarray:
    return img @ np.array([0.299, 0.587, 0.114], np.float32)


def color_jitter(img: np.ndarray, cfg: JitterConfig, rng: np.random.Generator) -> np.ndarray:
    """Brightness, contrast, saturation and hue in random order; float32 in [0, 1]."""
    img = img.astype(np.float32)
    for op in rng.permutation(4):
        if op == 0 and cfg.brightness > 0:
            img = img * rng.uniform(1 - cfg.brightness, 1 + cfg.brightness)
        elif op == 1 and cfg.contrast > 0:
            mean = _grey(img).mean()
            img = (img - mean) * rng.uniform(1 - cfg.contrast, 1 + cfg.contrast) + mean
        elif op == 2 and cfg.saturation > 0:
            grey = _grey(img)[..., None]
            img = (img - grey) * rng.uniform(1 - cfg.saturation, 1 + cfg.saturation) + grey
        elif op == 3 and cfg.hue > 0:
            hsv = cv2.cvtColor(np.clip(img, 0, 1), cv2.COLOR_RGB2HSV)  # H in degrees
            hsv[..., 0] = (hsv[..., 0] + 360.0 * rng.uniform(-cfg.hue, cfg.hue)) % 360.0
            img = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
        img = np.clip(img, 0, 1)
    return img


@dataclass
class SpatialConfig:
    crop: tuple[int, int] = (368, 496)  # (H, W)
    min_scale: float = -0.2  # log2 of the scale range
    max_scale: float = 0.5
    stretch: float = 0.2  # log2 range of the per-axis stretch
    stretch_prob: float = 0.8
    resize_prob: float = 0.8
    hflip_prob: float = 0.5
    vflip_prob: float = 0.1
    eraser_prob: float = 0.5
    photometric: bool = True


class FlowAugmentor:
    """Dense flow (Chairs, Things, Sintel, SynWoodScape)."""

    def __init__(self, spatial: SpatialConfig | None = None, jitter: JitterConfig | None = None):
        self.spatial = spatial or SpatialConfig()
        self.jitter = jitter or JitterConfig()

    def __call__(self, sample: dict, rng: np.random.Generator) -> dict:
        img1 = sample["img1"].astype(np.float32) / 255.0
        img2 = sample["img2"].astype(np.float32) / 255.0
        flow, valid = sample["flow"].astype(np.float32), sample["valid"].astype(bool)
        if self.spatial.photometric:
            img1, img2 = self.photometric(img1, img2, rng)
            img2 = self.eraser(img2, rng)
        img1, img2, flow, valid = self.spatial_transform(img1, img2, flow, valid, rng)
        return dict(sample, img1=img1, img2=img2, flow=flow, valid=valid)

    def photometric(self, img1, img2, rng):
        if rng.random() < self.jitter.asymmetric_prob:
            return color_jitter(img1, self.jitter, rng), color_jitter(img2, self.jitter, rng)
        # Symmetric: one draw applied to both frames stacked, so the statistics are joint.
        both = color_jitter(np.concatenate([img1, img2], axis=0), self.jitter, rng)
        return both[: img1.shape[0]], both[img1.shape[0] :]

    def eraser(self, img2, rng, bounds=(50, 100)):
        """Occlusion: 1–2 boxes of frame 2 replaced by its mean colour."""
        if rng.random() >= self.spatial.eraser_prob:
            return img2
        img2 = img2.copy()
        mean = img2.reshape(-1, 3).mean(axis=0)
        height, width = img2.shape[:2]
        for _ in range(int(rng.integers(1, 3))):
            x0, y0 = int(rng.integers(0, width)), int(rng.integers(0, height))
            dx, dy = int(rng.integers(*bounds)), int(rng.integers(*bounds))
            img2[y0 : y0 + dy, x0 : x0 + dx] = mean
        return img2

    def draw_scale(self, height, width, rng, margin=8):
        crop_h, crop_w = self.spatial.crop
        # Never shrink below the crop (plus a margin).
        min_scale = max((crop_h + margin) / height, (crop_w + margin) / width)
        scale = 2 ** rng.uniform(self.spatial.min_scale, self.spatial.max_scale)
        sx = sy = scale
        if rng.random() < self.spatial.stretch_prob:
            sx *= 2 ** rng.uniform(-self.spatial.stretch, self.spatial.stretch)
            sy *= 2 ** rng.uniform(-self.spatial.stretch, self.spatial.stretch)
        resize = rng.random() < self.spatial.resize_prob
        if not resize:
            sx = sy = 1.0
        return max(sx, min_scale), max(sy, min_scale), resize or min_scale > 1

    def spatial_transform(self, img1, img2, flow, valid, rng):
        height, width = img1.shape[:2]
        sx, sy, resize = self.draw_scale(height, width, rng)
        if resize:
            size = (int(round(width * sx)), int(round(height * sy)))
            sx, sy = size[0] / width, size[1] / height
            img1 = cv2.resize(img1, size, interpolation=cv2.INTER_LINEAR)
            img2 = cv2.resize(img2, size, interpolation=cv2.INTER_LINEAR)
            flow, valid = self.resize_flow(flow, valid, size, sx, sy)
        img1, img2, flow, valid = self.flip(img1, img2, flow, valid, rng)
        return self.crop(img1, img2, flow, valid, rng)

    def resize_flow(self, flow, valid, size, sx, sy):
        flow = cv2.resize(flow, size, interpolation=cv2.INTER_LINEAR) * np.array(
            [sx, sy], np.float32
        )
        valid = cv2.resize(valid.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST) > 0
        return flow, valid

    def flip(self, img1, img2, flow, valid, rng):
        if rng.random() < self.spatial.hflip_prob:
            img1, img2, flow, valid = (
                img1[:, ::-1],
                img2[:, ::-1],
                flow[:, ::-1] * np.array([-1, 1], np.float32),
                valid[:, ::-1],
            )
        if rng.random() < self.spatial.vflip_prob:
            img1, img2, flow, valid = (
                img1[::-1],
                img2[::-1],
                flow[::-1] * np.array([1, -1], np.float32),
                valid[::-1],
            )
        return img1, img2, flow, valid

    def crop(self, img1, img2, flow, valid, rng):
        crop_h, crop_w = self.spatial.crop
        height, width = img1.shape[:2]
        if height < crop_h or width < crop_w:
            raise ValueError(f"image {height}×{width} smaller than crop {crop_h}×{crop_w}")
        y0 = int(rng.integers(0, height - crop_h + 1))
        x0 = int(rng.integers(0, width - crop_w + 1))
        window = (slice(y0, y0 + crop_h), slice(x0, x0 + crop_w))
        return (np.ascontiguousarray(a[window]) for a in (img1, img2, flow, valid))


class SparseFlowAugmentor(FlowAugmentor):
    """Valid-masked flow (KITTI, HD1K): sparse resize, no vertical flip, milder scales."""

    def __init__(self, spatial: SpatialConfig | None = None, jitter: JitterConfig | None = None):
        spatial = spatial or SpatialConfig(min_scale=-0.2, max_scale=0.4)
        spatial.vflip_prob = 0.0
        spatial.stretch_prob = 0.0  # sparse GT is only rescaled isotropically
        jitter = jitter or JitterConfig(hue=0.3 / np.pi, asymmetric_prob=0.0)
        super().__init__(spatial, jitter)

    def resize_flow(self, flow, valid, size, sx, sy):
        new_w, new_h = size
        ys, xs = np.nonzero(valid)
        values = flow[ys, xs] * np.array([sx, sy], np.float32)
        new_x = np.round(xs * sx).astype(np.int64)
        new_y = np.round(ys * sy).astype(np.int64)
        inside = (new_x >= 0) & (new_x < new_w) & (new_y >= 0) & (new_y < new_h)
        out_flow = np.zeros((new_h, new_w, 2), np.float32)
        out_valid = np.zeros((new_h, new_w), bool)
        out_flow[new_y[inside], new_x[inside]] = values[inside]
        out_valid[new_y[inside], new_x[inside]] = True
        return out_flow, out_valid


def augmentor_for(sparse: bool, crop: tuple[int, int], **overrides) -> FlowAugmentor:
    spatial_fields = set(SpatialConfig.__dataclass_fields__)
    spatial = {k: v for k, v in overrides.items() if k in spatial_fields}
    jitter = {k: v for k, v in overrides.items() if k in JitterConfig.__dataclass_fields__}
    unknown = set(overrides) - spatial_fields - set(JitterConfig.__dataclass_fields__)
    if unknown:
        raise ValueError(f"unknown augmentation options {sorted(unknown)}")
    if sparse:
        base = SpatialConfig(crop=tuple(crop), min_scale=-0.2, max_scale=0.4)
        for k, v in spatial.items():
            setattr(base, k, v)
        aug = SparseFlowAugmentor(
            base, JitterConfig(**{"hue": 0.3 / np.pi, "asymmetric_prob": 0.0, **jitter})
        )
        return aug
    return FlowAugmentor(SpatialConfig(**{**spatial, "crop": tuple(crop)}), JitterConfig(**jitter))
