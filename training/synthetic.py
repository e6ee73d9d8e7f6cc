"""Procedural optical-flow scenes with exact ground truth, in the spirit of FlyingChairs and
AutoFlow: a moving textured background and several textured foreground objects, each with
its own affine motion and, optionally, a smooth non-rigid deformation.

Every layer is a texture in its own coordinates q. Frame t shows it at
``p = A_t·(q + d_t(q)) + c_t`` with d_1 = 0 and d_2 a sum of a few sinusoids whose gradient
stays below 0.25, so the map is invertible. Frame 1 is rendered with the affine inverse,
frame 2 with a fixed-point inverse that converges to 1e-6 px, and the flow of a pixel p of
frame 1 is the explicit forward map ``A_2·(q + d_2(q)) + c_2 − p`` of the layer that p shows:
exact by construction, with no flow interpolation. Object shapes are analytic (radial
harmonic blobs and super-ellipses), so occlusion is exact too: p is occluded when its
destination leaves the image or a higher layer covers it in frame 2.

Deterministic: a scene depends only on (seed, index) through numpy's Generator and OpenCV's
deterministic drawing and bilinear sampling, so the same seed gives the same bytes.
Variants: ``pinhole`` (the scene itself), ``lowlight`` (both frames through the low-light
degradation of ``lowlight.py`` with a per-scene seed) and ``fisheye`` (the pinhole scene seen
through a fisheye camera by ``fisheye.convert_pair``).

CLI: ``/usr/bin/python3 -m training.synthetic --out DIR --count N [--seed S] [--size HxW]
[--variant pinhole|lowlight|fisheye]`` writes ``NNNNN_img1.ppm``, ``NNNNN_img2.ppm``,
``NNNNN_flow.flo`` (FlyingChairs naming, so ``vkflow eval --dataset chairs`` reads it) and
``NNNNN_occ.png`` (255 = occluded), plus ``NNNNN_valid.png`` for fisheye scenes.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from . import flow_io
from .datasets import DATASETS, FlowDataset, FlowSample


@dataclass
class SceneConfig:
    height: int = 384
    width: int = 512
    objects: tuple[int, int] = (3, 9)  # foreground layers per scene, inclusive range
    # Motion limits in pixels at 512 px width; scaled with the width.
    object_translation: float = 130.0
    camera_translation: float = 40.0
    object_rotation_deg: float = 10.0
    camera_rotation_deg: float = 2.0
    object_scale_log2: float = 0.2
    camera_scale_log2: float = 0.06
    nonrigid_object_prob: float = 0.3
    nonrigid_camera_prob: float = 0.5
    nonrigid_max_gradient: float = 0.25  # keeps q + d(q) invertible by fixed-point iteration
    grain: float = 0.03  # largest std of the per-texture fine noise
    texture_blur: float = 0.0  # Gaussian σ applied to every texture (tests use smooth ones)
    # Driving scenes: with this probability the camera moves along a ground plane, whose
    # flow grows towards the bottom of the image (up to `road_flow` px there at 512 px width).
    road_prob: float = 0.0
    road_flow: float = 160.0

    @property
    def motion_scale(self) -> float:
        return self.width / 512.0


@dataclass
class Deformation:
    """d(q) = Σ_k a_k · sin(ω_k·q + φ_k), a smooth displacement of texture coordinates."""

    amplitudes: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # K×2
    frequencies: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # K×2 (rad/px)
    phases: np.ndarray = field(default_factory=lambda: np.zeros(0))  # K

    def __call__(self, qx: np.ndarray, qy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        dx, dy = np.zeros_like(qx), np.zeros_like(qy)
        for (ax, ay), (wx, wy), phase in zip(self.amplitudes, self.frequencies, self.phases):
            s = np.sin(wx * qx + wy * qy + phase)
            dx += ax * s
            dy += ay * s
        return dx, dy

    @property
    def bound(self) -> float:
        return float(np.abs(self.amplitudes).sum(axis=0).max()) if len(self.phases) else 0.0


@dataclass
class Layer:
    texture: np.ndarray  # Ht×Wt×3 float32 in [0, 1]
    origin: np.ndarray  # texture pixel of q = 0
    a1: np.ndarray  # 2×2
    c1: np.ndarray  # 2
    a2: np.ndarray
    c2: np.ndarray
    deformation: Deformation
    shape: dict | None  # None: the background, covering everything
    radius: float = math.inf  # bound of the shape's support in q
    # The ground plane: frame 2 shows q at c2 + H(q) (a homography, d = 0) instead of the
    # affine map, and the shape is the half-plane below the horizon q_y = 0.
    homography: np.ndarray | None = None

    def _ground_w(self, qx: np.ndarray, qy: np.ndarray) -> np.ndarray:
        h = self.homography
        return h[2, 0] * qx + h[2, 1] * qy + h[2, 2]

    def inside(self, qx: np.ndarray, qy: np.ndarray) -> np.ndarray:
        if self.shape is None:
            return np.ones(qx.shape, bool)
        s = self.shape
        if s["kind"] == "ground":  # below the horizon and in front of the camera in frame 2
            return (qy > 0) & (self._ground_w(qx, qy) > 1e-6)
        if s["kind"] == "blob":
            phi = np.arctan2(qy, qx)
            r = np.full_like(phi, s["radius"])
            for j, (b, psi) in enumerate(zip(s["harmonics"], s["phases"]), start=2):
                r += s["radius"] * b * np.cos(j * phi + psi)
            return qx * qx + qy * qy < r * r
        x, y = np.abs(qx) / s["half_width"], np.abs(qy) / s["half_height"]
        return x ** s["power"] + y ** s["power"] < 1.0

    def to_texture_frame1(self, px: np.ndarray, py: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        inv = np.linalg.inv(self.a1)
        x, y = px - self.c1[0], py - self.c1[1]
        return inv[0, 0] * x + inv[0, 1] * y, inv[1, 0] * x + inv[1, 1] * y

    def to_texture_frame2(
        self, px: np.ndarray, py: np.ndarray, tolerance: float = 1e-6
    ) -> tuple[np.ndarray, np.ndarray]:
        """Solves A_2·(q + d(q)) + c_2 = p by q ← A_2⁻¹(p − c_2) − d(q): a contraction, since
        |∇d| < 1."""
        x, y = px - self.c2[0], py - self.c2[1]
        if self.homography is not None:
            inv = np.linalg.inv(self.homography)
            w = inv[2, 0] * x + inv[2, 1] * y + inv[2, 2]
            ahead = w > 1e-6  # elsewhere the ray meets no ground: far outside the shape
            w = np.where(ahead, w, 1.0)
            qx = np.where(ahead, (inv[0, 0] * x + inv[0, 1] * y + inv[0, 2]) / w, 0.0)
            qy = np.where(ahead, (inv[1, 0] * x + inv[1, 1] * y + inv[1, 2]) / w, -1e6)
            return qx, qy
        inv = np.linalg.inv(self.a2)
        base_x, base_y = inv[0, 0] * x + inv[0, 1] * y, inv[1, 0] * x + inv[1, 1] * y
        qx, qy = base_x.copy(), base_y.copy()
        if not len(self.deformation.phases):
            return qx, qy
        for _ in range(60):
            dx, dy = self.deformation(qx, qy)
            nx, ny = base_x - dx, base_y - dy
            step = max(
                float(np.abs(nx - qx).max(initial=0.0)), float(np.abs(ny - qy).max(initial=0.0))
            )
            qx, qy = nx, ny
            if step < tolerance:
                break
        return qx, qy

    def to_screen_frame2(self, qx: np.ndarray, qy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.homography is not None:
            h, w = self.homography, self._ground_w(qx, qy)
            return (
                (h[0, 0] * qx + h[0, 1] * qy + h[0, 2]) / w + self.c2[0],
                (h[1, 0] * qx + h[1, 1] * qy + h[1, 2]) / w + self.c2[1],
            )
        dx, dy = self.deformation(qx, qy)
        x, y = qx + dx, qy + dy
        a = self.a2
        return a[0, 0] * x + a[0, 1] * y + self.c2[0], a[1, 0] * x + a[1, 1] * y + self.c2[1]

    def screen_box(self, frame: int, height: int, width: int) -> tuple[slice, slice] | None:
        """The pixels the layer can cover in a frame (all of them for the background)."""
        if self.shape is None or self.homography is not None:
            return slice(0, height), slice(0, width)
        a, c = (self.a1, self.c1) if frame == 1 else (self.a2, self.c2)
        extent = self.radius + (self.deformation.bound if frame == 2 else 0.0)
        half = extent * np.sqrt((a * a).sum(axis=1)) + 2.0
        x0, x1 = int(math.floor(c[0] - half[0])), int(math.ceil(c[0] + half[0])) + 1
        y0, y1 = int(math.floor(c[1] - half[1])), int(math.ceil(c[1] + half[1])) + 1
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, width), min(y1, height)
        if x0 >= x1 or y0 >= y1:
            return None
        return slice(y0, y1), slice(x0, x1)

    def sample(self, qx: np.ndarray, qy: np.ndarray) -> np.ndarray:
        # Reflection extends the texture to every q consistently, so both frames agree.
        mx = (qx + self.origin[0]).astype(np.float32)
        my = (qy + self.origin[1]).astype(np.float32)
        return cv2.remap(self.texture, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101)


# --- textures ---------------------------------------------------------------------------


def _smooth_noise(rng: np.random.Generator, height: int, width: int, cell: float) -> np.ndarray:
    gh, gw = int(height / cell) + 3, int(width / cell) + 3
    grid = rng.random((gh, gw)).astype(np.float32)
    up = cv2.resize(grid, (int(gw * cell), int(gh * cell)), interpolation=cv2.INTER_CUBIC)
    return up[:height, :width]


def _fractal(rng: np.random.Generator, height: int, width: int) -> np.ndarray:
    cell = float(2 ** rng.uniform(2, 7))
    persistence = rng.uniform(0.35, 0.7)
    total, amplitude = np.zeros((height, width), np.float32), 1.0
    while cell >= 1.0:
        total += amplitude * _smooth_noise(rng, height, width, cell)
        amplitude *= persistence
        cell /= 2.0
    total -= total.min()
    return total / max(float(total.max()), 1e-6)


def _palette(rng: np.random.Generator, field01: np.ndarray) -> np.ndarray:
    """Maps a [0, 1] field through a piecewise-linear ramp of 2–5 random colours."""
    count = int(rng.integers(2, 6))
    stops = np.sort(np.concatenate([[0.0, 1.0], rng.random(count - 2)]))
    colours = rng.random((count, 3))
    out = np.empty(field01.shape + (3,), np.float32)
    for ch in range(3):
        out[..., ch] = np.interp(field01, stops, colours[:, ch])
    return out


def _coordinates(height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float32)
    return xs, ys


def _pattern(rng: np.random.Generator, height: int, width: int) -> np.ndarray:
    kind = int(rng.integers(0, 4))
    if kind == 0:  # fractal noise through a palette
        return _palette(rng, _fractal(rng, height, width))
    xs, ys = _coordinates(height, width)
    angle = rng.uniform(0, np.pi)
    period = float(2 ** rng.uniform(2, 6))
    warp = rng.uniform(0, 6) * _fractal(rng, height, width)
    u = (xs * np.cos(angle) + ys * np.sin(angle)) * 2 * np.pi / period + warp
    if kind == 1:  # warped stripes
        return _palette(rng, 0.5 + 0.5 * np.sin(u))
    if kind == 2:  # warped checkerboard
        v = (-xs * np.sin(angle) + ys * np.cos(angle)) * 2 * np.pi / period + warp
        checks = (np.sin(u) * np.sin(v) > 0).astype(np.float32)
        return _palette(
            rng, cv2.GaussianBlur(checks, (0, 0), 0.7) * 0.8 + 0.2 * _fractal(rng, height, width)
        )
    # A colour gradient with fractal detail.
    ramp = (xs * np.cos(angle) + ys * np.sin(angle)) / max(height, width)
    ramp = (ramp - ramp.min()) / max(float(np.ptp(ramp)), 1e-6)
    return _palette(rng, np.clip(0.6 * ramp + 0.4 * _fractal(rng, height, width), 0, 1))


def _draw_shapes(rng: np.random.Generator, img: np.ndarray) -> None:
    height, width = img.shape[:2]
    scale = max(height, width)
    for _ in range(int(rng.integers(4, 40))):
        colour = tuple(float(c) for c in rng.random(3))
        thickness = -1 if rng.random() < 0.6 else int(rng.integers(1, 6))
        centre = (int(rng.integers(0, width)), int(rng.integers(0, height)))
        size = int(scale * 2 ** rng.uniform(-6, -1.5)) + 1
        kind = int(rng.integers(0, 4))
        if kind == 0:
            cv2.circle(img, centre, size, colour, thickness, cv2.LINE_AA)
        elif kind == 1:
            axes = (size, int(size * rng.uniform(0.2, 1.0)) + 1)
            cv2.ellipse(
                img,
                centre,
                axes,
                float(rng.uniform(0, 180)),
                0,
                360,
                colour,
                thickness,
                cv2.LINE_AA,
            )
        elif kind == 2:
            corner = (
                centre[0] + int(rng.integers(1, size + 2)),
                centre[1] + int(rng.integers(1, size + 2)),
            )
            cv2.rectangle(img, centre, corner, colour, thickness, cv2.LINE_AA)
        else:
            points = (
                np.array(centre) + rng.integers(-size, size + 1, (int(rng.integers(3, 7)), 2))
            ).astype(np.int32)
            cv2.polylines(img, [points], True, colour, max(thickness, 1), cv2.LINE_AA)


def make_texture(
    rng: np.random.Generator, height: int, width: int, grain: float, blur: float = 0.0
) -> np.ndarray:
    """A rich random texture: pattern, optional second pattern blended through a mask,
    drawn shapes, low-frequency shading and fine grain."""
    img = _pattern(rng, height, width)
    if rng.random() < 0.4:
        mask = (_fractal(rng, height, width) > rng.uniform(0.3, 0.7)).astype(np.float32)[..., None]
        img = img * mask + _pattern(rng, height, width) * (1 - mask)
    if rng.random() < 0.7:
        img = np.ascontiguousarray(img)
        _draw_shapes(rng, img)
    shading = 0.55 + 0.45 * _smooth_noise(rng, height, width, float(max(height, width)) / 2)
    img = img * shading[..., None]
    img = img + rng.normal(0, rng.uniform(0, grain), img.shape).astype(np.float32)
    if blur > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur)
    return np.clip(img, 0, 1).astype(np.float32)


# --- scenes -----------------------------------------------------------------------------


def _rotation(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def _translation(rng: np.random.Generator, limit: float) -> np.ndarray:
    """Heavy-tailed magnitudes: sub-pixel to `limit`, in a random direction."""
    pick = rng.random()
    if pick < 0.4:
        magnitude = math.exp(rng.uniform(math.log(0.05), math.log(limit / 6)))
    elif pick < 0.85:
        magnitude = rng.uniform(0, limit / 2)
    else:
        magnitude = rng.uniform(limit / 2, limit)
    angle = rng.uniform(0, 2 * np.pi)
    return magnitude * np.array([math.cos(angle), math.sin(angle)])


def _deformation(rng: np.random.Generator, cfg: SceneConfig, size: float) -> Deformation:
    count = int(rng.integers(1, 4))
    wavelengths = size * 2 ** rng.uniform(-1, 1.5, count)
    directions = rng.uniform(0, 2 * np.pi, count)
    omega = (2 * np.pi / wavelengths)[:, None] * np.stack(
        [np.cos(directions), np.sin(directions)], axis=1
    )
    # Share the gradient budget: Σ_k |a_k|·|ω_k| ≤ max_gradient.
    share = rng.dirichlet(np.ones(count)) * cfg.nonrigid_max_gradient * rng.uniform(0.3, 1.0)
    magnitude = share / (2 * np.pi / wavelengths)
    angles = rng.uniform(0, 2 * np.pi, count)
    amplitudes = (
        magnitude[:, None] * np.stack([np.cos(angles), np.sin(angles)], axis=1) / math.sqrt(2)
    )
    return Deformation(amplitudes, omega, rng.uniform(0, 2 * np.pi, count))


def _shape(rng: np.random.Generator, radius: float) -> tuple[dict, float]:
    if rng.random() < 0.55:
        harmonics = rng.dirichlet(np.ones(4)) * rng.uniform(0, 0.5)
        shape = {
            "kind": "blob",
            "radius": radius,
            "harmonics": harmonics,
            "phases": rng.uniform(0, 2 * np.pi, 4),
        }
        return shape, radius * (1 + float(harmonics.sum()))
    aspect = 2 ** rng.uniform(-1.2, 1.2)
    half_width, half_height = radius * math.sqrt(aspect), radius / math.sqrt(aspect)
    shape = {
        "kind": "superellipse",
        "half_width": half_width,
        "half_height": half_height,
        "power": float(2 ** rng.uniform(0, 3)),
    }
    return shape, math.hypot(half_width, half_height)


def make_scene(rng: np.random.Generator, cfg: SceneConfig) -> list[Layer]:
    height, width, scale = cfg.height, cfg.width, cfg.motion_scale
    centre = np.array([(width - 1) / 2, (height - 1) / 2])
    # Drawn only when enabled, so scenes without roads keep their bytes.
    road = cfg.road_prob > 0 and rng.random() < cfg.road_prob
    # Background: the camera's motion, with an optional smooth parallax-like deformation.
    th, tw = int(height * 1.6) + 16, int(width * 1.6) + 16
    a2 = _rotation(math.radians(rng.uniform(-1, 1) * cfg.camera_rotation_deg)) * (
        2 ** (rng.uniform(-1, 1) * cfg.camera_scale_log2)
    )
    deformation = (
        _deformation(rng, cfg, float(max(height, width)))
        if rng.random() < cfg.nonrigid_camera_prob
        else Deformation()
    )
    layers = [
        Layer(
            texture=make_texture(rng, th, tw, cfg.grain, cfg.texture_blur),
            origin=np.array([tw / 2, th / 2]),
            a1=np.eye(2),
            c1=centre,
            a2=a2,
            c2=centre + _translation(rng, cfg.camera_translation * scale),
            deformation=deformation,
            shape=None,
        )
    ]
    if road:
        layers = _road(rng, cfg, layers[0])
    for _ in range(int(rng.integers(cfg.objects[0], cfg.objects[1] + 1))):
        radius = width * 2 ** rng.uniform(math.log2(0.04), math.log2(0.25))
        shape, bound = _shape(rng, radius)
        side = int(2 * bound) + 8
        a1 = _rotation(rng.uniform(0, 2 * np.pi))
        motion = _rotation(math.radians(rng.uniform(-1, 1) * cfg.object_rotation_deg)) * (
            2 ** (rng.uniform(-1, 1) * cfg.object_scale_log2)
        )
        c1 = np.array([rng.uniform(-0.1, 1.1) * width, rng.uniform(-0.1, 1.1) * height])
        deformation = (
            _deformation(rng, cfg, radius)
            if rng.random() < cfg.nonrigid_object_prob
            else Deformation()
        )
        layers.append(
            Layer(
                texture=make_texture(rng, side, side, cfg.grain, cfg.texture_blur),
                origin=np.array([side / 2, side / 2]),
                a1=a1,
                c1=c1,
                a2=motion @ a1,
                c2=c1 + _translation(rng, cfg.object_translation * scale),
                deformation=deformation,
                shape=shape,
                radius=bound,
            )
        )
    return layers


def _road(rng: np.random.Generator, cfg: SceneConfig, far: Layer) -> list[Layer]:
    """A camera driving over a ground plane: the plane's flow, exact through the homography
    p' − h = (p − h) / (1 − k·(y − h_y)) about the horizon point h, with k = T/(f·height of
    the camera) set by the flow at the bottom row; the far background (everything above
    the horizon) expands about h by a fraction of the ground's rate."""
    height, width, scale = cfg.height, cfg.width, cfg.motion_scale
    horizon = np.array(
        [(width - 1) / 2 + rng.uniform(-0.1, 0.1) * width, rng.uniform(0.3, 0.55) * height]
    )
    below = height - 1 - horizon[1]  # rows of ground under the horizon
    forward = rng.random() < 0.85
    limit = cfg.road_flow * scale if forward else min(cfg.road_flow * scale, 0.5 * below)
    bottom_flow = float(np.linalg.norm(_translation(rng, limit)))
    k = bottom_flow / (below * (below + bottom_flow))
    if not forward:
        k = -bottom_flow / (below * (below - bottom_flow))
    roll = _rotation(math.radians(rng.uniform(-0.5, 0.5) * cfg.camera_rotation_deg))
    shift = np.array(
        [rng.uniform(-1, 1) * cfg.camera_translation * scale / 3, rng.uniform(-3, 3) * scale]
    )
    steer = np.eye(3)
    steer[:2, :2], steer[:2, 2] = roll, shift
    ground_rate = 1 / (1 - k * below) - 1  # the bottom row's expansion
    far.c1 = horizon
    far.c2 = horizon + shift
    far.a2 = roll * (1 + rng.uniform(0, 0.3) * ground_rate)
    th, tw = far.texture.shape[:2]
    ground = Layer(
        texture=make_texture(rng, th, tw, cfg.grain, cfg.texture_blur),
        origin=np.array([tw / 2, th / 4]),
        a1=np.eye(2),
        c1=horizon,
        a2=np.eye(2),
        c2=horizon,
        deformation=Deformation(),
        shape={"kind": "ground"},
        homography=steer @ np.array([[1.0, 0, 0], [0, 1, 0], [0, -k, 1]]),
    )
    return [far, ground]


@dataclass
class RenderedScene:
    img1: np.ndarray  # H×W×3 uint8
    img2: np.ndarray
    flow: np.ndarray  # H×W×2 float32, frame 1 → frame 2, defined everywhere
    occlusion: np.ndarray  # H×W bool: the destination leaves the image or is covered
    layer1: np.ndarray  # H×W int: the layer each pixel of frame 1 shows
    layer2: np.ndarray


def render(layers: list[Layer], height: int, width: int) -> RenderedScene:
    xs, ys = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    img1 = np.zeros((height, width, 3), np.float32)
    img2 = np.zeros_like(img1)
    flow = np.zeros((height, width, 2), np.float64)
    layer1 = np.zeros((height, width), np.int32)
    layer2 = np.zeros_like(layer1)
    for index, layer in enumerate(layers):
        box = layer.screen_box(1, height, width)
        if box is not None:
            px, py = xs[box], ys[box]
            qx, qy = layer.to_texture_frame1(px, py)
            inside = layer.inside(qx, qy)
            colour = layer.sample(qx, qy)
            tx, ty = layer.to_screen_frame2(qx, qy)
            img1[box][inside] = colour[inside]
            flow[box][inside] = np.stack([tx - px, ty - py], axis=-1)[inside]
            layer1[box][inside] = index
        box = layer.screen_box(2, height, width)
        if box is not None:
            qx, qy = layer.to_texture_frame2(xs[box], ys[box])
            inside = layer.inside(qx, qy)
            img2[box][inside] = layer.sample(qx, qy)[inside]
            layer2[box][inside] = index
    # Occlusion: the destination leaves the image, or a layer above covers it in frame 2.
    tx, ty = xs + flow[..., 0], ys + flow[..., 1]
    occluded = (tx < 0) | (tx > width - 1) | (ty < 0) | (ty > height - 1)
    for index, layer in enumerate(layers[1:], start=1):
        below = (layer1 < index) & ~occluded
        if not below.any():
            continue
        qx, qy = layer.to_texture_frame2(tx[below], ty[below])
        occluded.reshape(-1)[np.flatnonzero(below)[layer.inside(qx, qy)]] = True
    return RenderedScene(
        img1=np.round(img1 * 255).astype(np.uint8),
        img2=np.round(img2 * 255).astype(np.uint8),
        flow=flow.astype(np.float32),
        occlusion=occluded,
        layer1=layer1,
        layer2=layer2,
    )


# --- variants ---------------------------------------------------------------------------

VARIANTS = ("pinhole", "lowlight", "fisheye")


def scene_rng(seed: int, index: int) -> np.random.Generator:
    return np.random.default_rng([int(seed), 7, int(index)])


def generate(
    seed: int,
    index: int,
    cfg: SceneConfig | None = None,
    variant: str = "pinhole",
    fisheye_camera=None,
) -> FlowSample:
    """One sample: img1, img2 (uint8), flow, valid, occlusion (H×W bool)."""
    if variant not in VARIANTS:
        raise ValueError(f"unknown variant {variant!r}; expected one of {VARIANTS}")
    cfg = cfg or SceneConfig()
    rng = scene_rng(seed, index)
    if variant == "fisheye":
        from . import fisheye

        camera = fisheye_camera or fisheye.default_camera(cfg.height, cfg.width)
        # Render the pinhole scene larger than the output so the fisheye sees detail.
        pinhole_cfg = SceneConfig(
            **{
                **cfg.__dict__,
                "height": int(cfg.height * 1.25) // 8 * 8,
                "width": int(cfg.width * 1.25) // 8 * 8,
            }
        )
        scene = render(make_scene(rng, pinhole_cfg), pinhole_cfg.height, pinhole_cfg.width)
        pinhole = fisheye.PinholeCamera.from_fov(
            pinhole_cfg.width, pinhole_cfg.height, fisheye.DEFAULT_PINHOLE_FOV
        )
        out = fisheye.convert_pair(
            scene.img1,
            scene.img2,
            scene.flow,
            np.ones(scene.flow.shape[:2], bool),
            pinhole,
            camera,
            occlusion=scene.occlusion,
        )
        return FlowSample(
            img1=out.img1,
            img2=out.img2,
            flow=out.flow,
            valid=out.valid,
            occlusion=out.occlusion,
            sparse=False,
        )
    scene = render(make_scene(rng, cfg), cfg.height, cfg.width)
    img1, img2 = scene.img1, scene.img2
    if variant == "lowlight":
        img1, img2 = degrade_lowlight(img1, img2, seed, index)
    valid = np.ones(scene.flow.shape[:2], bool)
    return FlowSample(
        img1=img1, img2=img2, flow=scene.flow, valid=valid, occlusion=scene.occlusion, sparse=False
    )


def degrade_lowlight(
    img1: np.ndarray, img2: np.ndarray, seed: int, index: int
) -> tuple[np.ndarray, np.ndarray]:
    """Both frames through the framework's low-light chain with darkening and noise always
    on (then re-amplified, as a camera's gain would), seeded by (seed, index)."""
    import torch

    from . import lowlight

    cfg = lowlight.LowLightConfig.from_dict({"darken": {"prob": 1.0}, "noise": {"prob": 1.0}})
    generator = torch.Generator().manual_seed(
        int(np.random.default_rng([int(seed), 11, int(index)]).integers(2**62))
    )

    def tensor(img):
        return torch.from_numpy(img.astype(np.float32) / 255.0).permute(2, 0, 1)[None]

    dark1, dark2 = lowlight.LowLightDegrader(cfg)(tensor(img1), tensor(img2), generator)

    def image(t):
        return np.round(t[0].permute(1, 2, 0).clamp(0, 1).numpy() * 255).astype(np.uint8)

    return image(dark1), image(dark2)


class SyntheticFlow(FlowDataset):
    """The generator as a training set: sample i is scene (seed, i) of `variant`. `count`
    only bounds the indices the mixture draws from. `cameras` (fisheye variant): calibration
    files (``fisheye.load_camera``), resized to `size`; scene i is seen by camera i mod their
    number. Without them every scene uses ``fisheye.default_camera``."""

    def __init__(
        self,
        root=None,
        count: int = 1_000_000,
        size: tuple[int, int] = (384, 512),
        variant: str = "pinhole",
        scene_seed: int = 0,
        scene: dict | None = None,
        cameras: list[str] | None = None,
        transform=None,
        seed: int = 0,
    ):
        super().__init__(transform, seed)
        if variant not in VARIANTS:
            raise ValueError(f"unknown variant {variant!r}; expected one of {VARIANTS}")
        self.variant, self.scene_seed = variant, scene_seed
        self.cfg = SceneConfig(**{**(scene or {}), "height": int(size[0]), "width": int(size[1])})
        self.entries = [None] * int(count)  # type: ignore[list-item]
        self.cameras = []
        if cameras:
            if variant != "fisheye":
                raise ValueError("cameras apply to the fisheye variant only")
            from . import fisheye

            self.cameras = [
                fisheye.load_camera(path, self.cfg.width, self.cfg.height) for path in cameras
            ]

    def load(self, index: int) -> FlowSample:
        camera = self.cameras[index % len(self.cameras)] if self.cameras else None
        return generate(self.scene_seed, index, self.cfg, self.variant, fisheye_camera=camera)


DATASETS["synthetic"] = SyntheticFlow


def write_sample(out: Path, index: int, sample: FlowSample) -> None:
    stem = out / f"{index:05d}"
    cv2.imwrite(f"{stem}_img1.ppm", cv2.cvtColor(sample["img1"], cv2.COLOR_RGB2BGR))
    cv2.imwrite(f"{stem}_img2.ppm", cv2.cvtColor(sample["img2"], cv2.COLOR_RGB2BGR))
    flow = np.array(sample["flow"], np.float32)
    flow[~np.asarray(sample["valid"], bool)] = 1e10  # .flo's "unknown"
    flow_io.write_flo(f"{stem}_flow.flo", flow)
    cv2.imwrite(f"{stem}_occ.png", np.asarray(sample["occlusion"], np.uint8) * 255)
    if not np.asarray(sample["valid"], bool).all():
        cv2.imwrite(f"{stem}_valid.png", np.asarray(sample["valid"], np.uint8) * 255)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python3 -m training.synthetic",
        description="Writes generated flow scenes (FlyingChairs naming).",
    )
    parser.add_argument("--out", required=True, type=Path)
    parser.add_argument("--count", type=int, default=16)
    parser.add_argument("--first", type=int, default=0, help="index of the first scene")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--size", default="384x512", help="HxW")
    parser.add_argument("--variant", choices=VARIANTS, default="pinhole")
    args = parser.parse_args(argv)
    try:
        height, width = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        print(f"synthetic: error: --size must be HxW, got {args.size!r}", file=sys.stderr)
        return 2
    if height < 16 or width < 16 or args.count < 0:
        print(
            "synthetic: error: --size must be at least 16x16 and --count non-negative",
            file=sys.stderr,
        )
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    cfg = SceneConfig(height=height, width=width)
    for index in range(args.first, args.first + args.count):
        write_sample(args.out, index, generate(args.seed, index, cfg, args.variant))
    print(f"synthetic: wrote {args.count} {args.variant} scenes of {height}x{width} to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
