"""Fisheye camera models and fisheye versions of pinhole flow data (docs/ARCHITECTURE.md §7).

The numpy twin of vkflow's C++ converter (``vkflow fisheye-convert``): the same models and
the same per-pixel rules, in float64, so one is tested against the other.

- ``RadialPolyCamera``: WoodScape / SynWoodScape ``radial_poly`` of order 4.
- ``MeiCamera``: the unified model of KITTI-360's fisheye cameras.
- ``PinholeCamera``: the source camera, given or from an assumed horizontal field of view.

``convert_pair`` renders a pinhole pair as the fisheye camera (same optical centre and axis)
sees it and computes its flow exactly: for a fisheye pixel p, its ray hits the pinhole image
at x; x moves to x + f(x); projecting that back gives p′ and the flow p′ − p. Images are
sampled bilinearly; the flow is the bilinear mean over the valid neighbours of x, valid
only when those carry more than half of the weight.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

DEFAULT_PINHOLE_FOV = 120.0  # degrees, horizontal, for generated scenes


def _as_array(*values):
    return [np.asarray(v, np.float64) for v in values]


@dataclass
class PinholeCamera:
    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    @staticmethod
    def from_fov(width: int, height: int, fov_deg: float) -> "PinholeCamera":
        if not 0.0 < fov_deg < 180.0:
            raise ValueError(f"pinhole field of view must be in (0, 180) degrees, got {fov_deg}")
        f = (width / 2.0) / math.tan(math.radians(fov_deg) / 2.0)
        return PinholeCamera(f, f, (width - 1) / 2.0, (height - 1) / 2.0, width, height)


@dataclass
class RadialPolyCamera:
    k: tuple[float, float, float, float]
    cx: float
    cy: float
    aspect: float
    width: int
    height: int

    def __post_init__(self):
        if not self.k[0] > 0:
            raise ValueError(
                "radial_poly: k1 must be positive (the polynomial must increase at 0), "
                f"got {self.k[0]}"
            )
        self.theta_max = self._theta_max()
        self.rho_max = self.rho(self.theta_max)

    @staticmethod
    def from_intrinsics(intrinsic: dict) -> "RadialPolyCamera":
        missing = [
            key
            for key in (
                "k1",
                "k2",
                "k3",
                "k4",
                "cx_offset",
                "cy_offset",
                "aspect_ratio",
                "width",
                "height",
            )
            if key not in intrinsic
        ]
        if missing:
            raise ValueError(f"radial_poly calibration lacks {', '.join(missing)}")
        if intrinsic.get("model", "radial_poly") != "radial_poly":
            raise ValueError(f"unsupported camera model {intrinsic['model']!r}")
        width, height = float(intrinsic["width"]), float(intrinsic["height"])
        return RadialPolyCamera(
            k=tuple(float(intrinsic[f"k{i}"]) for i in range(1, 5)),
            cx=float(intrinsic["cx_offset"]) + width / 2 - 0.5,
            cy=float(intrinsic["cy_offset"]) + height / 2 - 0.5,
            aspect=float(intrinsic["aspect_ratio"]),
            width=int(round(width)),
            height=int(round(height)),
        )

    def resized(self, width: int, height: int) -> "RadialPolyCamera":
        sx, sy = width / self.width, height / self.height
        return RadialPolyCamera(
            tuple(k * sx for k in self.k),
            self.cx * sx,
            self.cy * sy,
            self.aspect * sy / sx,
            width,
            height,
        )

    def rho(self, theta):
        k1, k2, k3, k4 = self.k
        return theta * (k1 + theta * (k2 + theta * (k3 + theta * k4)))

    def _drho(self, theta):
        k1, k2, k3, k4 = self.k
        return k1 + theta * (2 * k2 + theta * (3 * k3 + theta * 4 * k4))

    def _theta_max(self) -> float:
        """The first θ in (0, π] where ρ stops increasing, else π."""
        k1, k2, k3, k4 = self.k
        roots = np.roots([4 * k4, 3 * k3, 2 * k2, k1]) if any((k2, k3, k4)) else np.array([])
        real = [
            r.real for r in np.atleast_1d(roots) if abs(r.imag) < 1e-12 and 0 < r.real <= math.pi
        ]
        return min(real) if real else math.pi

    def project(self, x, y, z):
        x, y, z = _as_array(x, y, z)
        chi = np.hypot(x, y)
        theta = np.arctan2(chi, z)
        rho = self.rho(theta)
        with np.errstate(invalid="ignore", divide="ignore"):
            ux = np.where(chi > 0, rho * x / chi, 0.0)
            uy = np.where(chi > 0, rho * y / chi, 0.0)
        valid = np.isfinite(theta) & (theta <= self.theta_max) & ((chi > 0) | (z > 0))
        return ux + self.cx, uy * self.aspect + self.cy, valid

    def unproject(self, u, v):
        u, v = _as_array(u, v)
        dx, dy = u - self.cx, (v - self.cy) / self.aspect
        rho = np.hypot(dx, dy)
        valid = np.isfinite(rho) & (rho <= self.rho_max)
        target = np.where(valid, rho, 0.0)
        theta = target / self.k[0]
        for _ in range(30):
            theta = np.clip(
                theta - (self.rho(theta) - target) / self._drho(theta), 0.0, self.theta_max
            )
        valid &= np.abs(self.rho(theta) - target) <= 1e-9 * np.maximum(1.0, target)
        s = np.sin(theta)
        with np.errstate(invalid="ignore", divide="ignore"):
            rx = np.where(rho > 0, s * dx / rho, 0.0)
            ry = np.where(rho > 0, s * dy / rho, 0.0)
        return rx, ry, np.cos(theta), valid


@dataclass
class MeiCamera:
    xi: float
    k1: float
    k2: float
    p1: float
    p2: float
    gamma1: float
    gamma2: float
    u0: float
    v0: float
    width: int
    height: int

    def resized(self, width: int, height: int) -> "MeiCamera":
        sx, sy = width / self.width, height / self.height
        return MeiCamera(
            self.xi,
            self.k1,
            self.k2,
            self.p1,
            self.p2,
            self.gamma1 * sx,
            self.gamma2 * sy,
            self.u0 * sx,
            self.v0 * sy,
            width,
            height,
        )

    def _distort(self, x, y):
        r2 = x * x + y * y
        radial = 1 + self.k1 * r2 + self.k2 * r2 * r2
        return (
            x * radial + 2 * self.p1 * x * y + self.p2 * (r2 + 2 * x * x),
            y * radial + self.p1 * (r2 + 2 * y * y) + 2 * self.p2 * x * y,
        )

    def project(self, x, y, z):
        x, y, z = _as_array(x, y, z)
        norm = np.sqrt(x * x + y * y + z * z)
        with np.errstate(invalid="ignore", divide="ignore"):
            xs, ys, zs = x / norm, y / norm, z / norm
            denom = zs + self.xi
            mx, my = xs / denom, ys / denom
        # The sphere-to-plane map is one to one only while z_s > −1/ξ.
        valid = np.isfinite(mx) & np.isfinite(my) & (denom > 1e-9) & (norm > 0)
        if self.xi > 1:
            valid &= zs > -1.0 / self.xi
        dx, dy = self._distort(np.where(valid, mx, 0.0), np.where(valid, my, 0.0))
        return self.gamma1 * dx + self.u0, self.gamma2 * dy + self.v0, valid

    def unproject(self, u, v):
        u, v = _as_array(u, v)
        xd, yd = (u - self.u0) / self.gamma1, (v - self.v0) / self.gamma2
        valid = np.isfinite(xd) & np.isfinite(yd)
        xd, yd = np.where(valid, xd, 0.0), np.where(valid, yd, 0.0)
        x, y = xd.copy(), yd.copy()
        for _ in range(100):
            r2 = x * x + y * y
            radial = 1 + self.k1 * r2 + self.k2 * r2 * r2
            tx = 2 * self.p1 * x * y + self.p2 * (r2 + 2 * x * x)
            ty = self.p1 * (r2 + 2 * y * y) + 2 * self.p2 * x * y
            x, y = (xd - tx) / radial, (yd - ty) / radial
        ex, ey = self._distort(x, y)
        valid &= np.hypot(ex - xd, ey - yd) <= 1e-10 * np.maximum(1.0, np.hypot(xd, yd))
        r2 = x * x + y * y
        disc = 1 + (1 - self.xi * self.xi) * r2
        valid &= disc >= 0
        zeta = (self.xi + np.sqrt(np.maximum(disc, 0.0))) / (1 + r2)
        return zeta * x, zeta * y, zeta - self.xi, valid


def load_camera(path: str | Path, width: int | None = None, height: int | None = None):
    """A WoodScape / SynWoodScape calibration or a KITTI-360 MEI file (told apart by
    content), resized to (width, height) when given."""
    with open(path) as f:
        data = json.load(f)
    if "intrinsic" in data:
        camera = RadialPolyCamera.from_intrinsics(data["intrinsic"])
    elif "cam_params" in data:
        p = data["cam_params"]
        if p.get("camera_model", "MEI") != "MEI":
            raise ValueError(f"{path}: unsupported camera model {p.get('camera_model')!r}")
        camera = MeiCamera(
            p["xi"],
            p["k1"],
            p["k2"],
            p["p1"],
            p["p2"],
            p["fx"],
            p["fy"],
            p["cx"],
            p["cy"],
            int(data.get("image_width", 1400)),
            int(data.get("image_height", 1400)),
        )
    else:
        raise ValueError(
            f"{path}: neither a radial_poly ('intrinsic') nor a MEI ('cam_params') calibration"
        )
    if width is not None and height is not None:
        camera = camera.resized(width, height)
    return camera


def default_camera(height: int, width: int) -> RadialPolyCamera:
    """A generic surround-view lens for generated data: equidistant-like with a mild
    cubic term, 180° across the width, centred."""
    f = width / math.pi
    return RadialPolyCamera(
        (f, 0.0, 0.02 * f, 0.0), (width - 1) / 2.0, (height - 1) / 2.0, 1.0, width, height
    )


@dataclass
class ConvertedPair:
    img1: np.ndarray  # H×W×3 uint8
    img2: np.ndarray
    flow: np.ndarray  # H×W×2 float32
    valid: np.ndarray  # H×W bool: the flow is known
    mask: np.ndarray  # H×W bool: the pixel sees the pinhole image
    occlusion: np.ndarray | None


def _neighbours(x: np.ndarray, y: np.ndarray, width: int, height: int):
    """The 4 bilinear neighbours of points inside the image, with weights; a neighbour of
    zero weight is clamped onto the image (it never contributes)."""
    x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    a, b = x - x0, y - y0
    x1, y1 = np.minimum(x0 + 1, width - 1), np.minimum(y0 + 1, height - 1)
    return [
        (y0, x0, (1 - a) * (1 - b)),
        (y0, x1, a * (1 - b)),
        (y1, x0, (1 - a) * b),
        (y1, x1, a * b),
    ]


def convert_pair(
    img1, img2, flow, valid, pinhole: PinholeCamera, camera, occlusion=None
) -> ConvertedPair:
    height_in, width_in = flow.shape[:2]
    if img1.shape[:2] != (height_in, width_in) or img2.shape[:2] != (height_in, width_in):
        raise ValueError(
            f"images {img1.shape[:2]} / {img2.shape[:2]} and flow {flow.shape[:2]} differ in size"
        )
    width, height = camera.width, camera.height
    us, vs = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    rx, ry, rz, seen = camera.unproject(us, vs)
    seen &= rz > 1e-9
    with np.errstate(invalid="ignore", divide="ignore"):
        x = pinhole.fx * rx / rz + pinhole.cx
        y = pinhole.fy * ry / rz + pinhole.cy
    seen &= (x >= 0) & (x <= width_in - 1) & (y >= 0) & (y <= height_in - 1)
    x, y = np.where(seen, x, 0.0), np.where(seen, y, 0.0)
    taps = _neighbours(x, y, width_in, height_in)

    def sample_image(img):
        acc = sum(w[..., None] * img[yy, xx].astype(np.float64) for yy, xx, w in taps)
        out = np.clip(np.floor(acc + 0.5), 0, 255).astype(np.uint8)
        out[~seen] = 0
        return out

    flow = np.asarray(flow, np.float64)
    valid = np.asarray(valid, bool)
    weight = sum(np.where(valid[yy, xx], w, 0.0) for yy, xx, w in taps)
    fu = sum(np.where(valid[yy, xx], w * flow[yy, xx, 0], 0.0) for yy, xx, w in taps)
    fv = sum(np.where(valid[yy, xx], w * flow[yy, xx, 1], 0.0) for yy, xx, w in taps)
    known = seen & (weight > 0.5)
    with np.errstate(invalid="ignore", divide="ignore"):
        x2, y2 = x + fu / weight, y + fv / weight
    pu, pv, projected = camera.project(
        (x2 - pinhole.cx) / pinhole.fx, (y2 - pinhole.cy) / pinhole.fy, np.ones_like(x2)
    )
    known &= projected & np.isfinite(pu) & np.isfinite(pv)
    out_flow = np.zeros((height, width, 2), np.float32)
    out_flow[..., 0] = np.where(known, pu - us, 0.0)
    out_flow[..., 1] = np.where(known, pv - vs, 0.0)
    occ = None
    if occlusion is not None:
        occ = (
            np.asarray(occlusion, bool)[np.round(y).astype(np.int64), np.round(x).astype(np.int64)]
            & seen
        )
    return ConvertedPair(sample_image(img1), sample_image(img2), out_flow, known, seen, occ)


def rotation_matrix(yaw_deg: float, pitch_deg: float, roll_deg: float = 0.0) -> np.ndarray:
    """Camera rotation: yaw about y (down), pitch about x (right), roll about z (forward)."""
    a, b, c = (math.radians(v) for v in (yaw_deg, pitch_deg, roll_deg))
    yaw = np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])
    pitch = np.array([[1, 0, 0], [0, math.cos(b), -math.sin(b)], [0, math.sin(b), math.cos(b)]])
    roll = np.array([[math.cos(c), -math.sin(c), 0], [math.sin(c), math.cos(c), 0], [0, 0, 1]])
    return yaw @ pitch @ roll


def _warp_rays(camera, rotation: np.ndarray, us: np.ndarray, vs: np.ndarray):
    x, y, z, ok = camera.unproject(us, vs)
    rx, ry, rz = np.einsum("ij,jhw->ihw", rotation, np.stack([x, y, z]))
    pu, pv, ok2 = camera.project(rx, ry, rz)
    return pu, pv, ok & ok2


def rotated_view(
    img: np.ndarray, camera, rotation: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A second frame of a fisheye image as the same camera, turned by `rotation`, sees the
    (distant) scene, and the exact flow frame 1 → frame 2: frame 2 at p shows frame 1 at
    project(R·unproject(p)), so frame 1's pixel q moves to project(Rᵀ·unproject(q)).
    Returns (frame 2, flow, valid); frame 2 is bilinear and black where it leaves frame 1."""
    height, width = img.shape[:2]
    if (width, height) != (camera.width, camera.height):
        raise ValueError(f"image is {width}x{height}, the camera {camera.width}x{camera.height}")
    us, vs = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    su, sv, seen = _warp_rays(camera, rotation, us, vs)
    seen &= (su >= 0) & (su <= width - 1) & (sv >= 0) & (sv <= height - 1)
    su, sv = np.where(seen, su, 0.0), np.where(seen, sv, 0.0)
    acc = sum(
        w[..., None] * img[yy, xx].astype(np.float64)
        for yy, xx, w in _neighbours(su, sv, width, height)
    )
    frame2 = np.clip(np.floor(acc + 0.5), 0, 255).astype(np.uint8)
    frame2[~seen] = 0
    tu, tv, valid = _warp_rays(camera, rotation.T, us, vs)
    valid &= (tu >= 0) & (tu <= width - 1) & (tv >= 0) & (tv <= height - 1)
    flow = np.stack([np.where(valid, tu - us, 0.0), np.where(valid, tv - vs, 0.0)], axis=-1).astype(
        np.float32
    )
    return frame2, flow, valid


def main(argv: list[str] | None = None) -> int:
    import argparse
    import sys

    import cv2

    from . import flow_io

    parser = argparse.ArgumentParser(
        prog="python3 -m training.fisheye",
        description="Makes a fisheye pair with exact flow from one fisheye image by turning the "
        "camera (rotated_view).",
    )
    parser.add_argument("image")
    parser.add_argument("--camera", required=True, help="calibration JSON of the image's camera")
    parser.add_argument("--yaw", type=float, default=2.0, help="degrees")
    parser.add_argument("--pitch", type=float, default=1.0, help="degrees")
    parser.add_argument("--roll", type=float, default=0.0, help="degrees")
    parser.add_argument(
        "-o", "--out", required=True, help="output folder: frame_1.png, frame_2.png, flow.flo"
    )
    args = parser.parse_args(argv)
    img = cv2.imread(args.image, cv2.IMREAD_COLOR)
    if img is None:
        print(f"fisheye: error: cannot read image {args.image}", file=sys.stderr)
        return 2
    try:
        camera = load_camera(args.camera)
        if (img.shape[1], img.shape[0]) != (camera.width, camera.height):
            camera = camera.resized(img.shape[1], img.shape[0])
        frame2, flow, valid = rotated_view(
            img, camera, rotation_matrix(args.yaw, args.pitch, args.roll)
        )
    except (OSError, ValueError, KeyError) as err:
        print(f"fisheye: error: {err}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out / "frame_1.png"), img)
    cv2.imwrite(str(out / "frame_2.png"), frame2)
    flow[~valid] = 1e10
    flow_io.write_flo(out / "flow.flo", flow)
    print(
        f"fisheye: wrote {out}/frame_1.png, frame_2.png, flow.flo "
        f"({valid.mean():.1%} of pixels with flow)"
    )
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main())
