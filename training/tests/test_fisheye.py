"""The numpy fisheye models and converter (the twin of vkflow's C++ fisheye-convert)."""

import math

import cv2
import numpy as np
import pytest

from training import fisheye, flow_io

from .conftest import require_shared, require_vkflow_bin

CALIBRATIONS = {
    # file: (horizontal FOV through the principal point, largest ray angle at a corner), degrees
    "woodscape/front.json": (189.65, 112.91),
    "synwoodscape/FV.json": (188.35, 110.55),
    "synwoodscape/MVL.json": (186.94, 109.45),
    "synwoodscape/MVR.json": (188.01, 109.89),
    "synwoodscape/RV.json": (187.83, 110.34),
    "kitti360/kitti360_sample.json": (
        198.00,
        None,
    ),  # MEI: the corners lie outside its image circle
}


def ray_angle(camera, u, v):
    x, y, z, ok = camera.unproject(np.atleast_1d(u), np.atleast_1d(v))
    return np.degrees(np.arctan2(np.hypot(x, y), z)), ok


def centre(camera):
    return (
        (camera.cx, camera.cy)
        if isinstance(camera, fisheye.RadialPolyCamera)
        else (camera.u0, camera.v0)
    )


@pytest.mark.parametrize("name", sorted(CALIBRATIONS))
def test_round_trip_over_the_image_and_field_of_view(name):
    camera = fisheye.load_camera(require_shared(f"data/fisheye/{name}"))
    us, vs = np.meshgrid(
        np.linspace(0, camera.width - 1, 257), np.linspace(0, camera.height - 1, 203)
    )
    x, y, z, ok = camera.unproject(us, vs)
    u2, v2, ok2 = camera.project(x, y, z)
    assert ok.mean() > 0.85 and (ok2 | ~ok).all()
    assert np.hypot(u2 - us, v2 - vs)[ok].max() < 1e-6
    # And rays → pixels → rays.
    x3, y3, z3, ok3 = camera.unproject(u2, v2)
    assert np.abs(np.stack([x3 - x, y3 - y, z3 - z]))[:, ok & ok3].max() < 1e-9
    cx, cy = centre(camera)
    (left,), _ = ray_angle(camera, 0, cy)
    (right,), _ = ray_angle(camera, camera.width - 1, cy)
    horizontal, corner = CALIBRATIONS[name]
    assert left + right == pytest.approx(horizontal, abs=0.01)
    corners, corner_ok = ray_angle(
        camera,
        [0, camera.width - 1, 0, camera.width - 1],
        [0, 0, camera.height - 1, camera.height - 1],
    )
    if corner is None:
        assert not corner_ok.any()
    else:
        assert corners.max() == pytest.approx(corner, abs=0.01)


def test_invalid_inputs_give_defined_results():
    camera = fisheye.load_camera(require_shared("data/fisheye/woodscape/front.json"))
    _, _, ok = camera.project([np.nan, 0.0], [0.0, 0.0], [1.0, -1.0])
    assert not ok[0] and not ok[1]  # NaN; straight behind the camera (θ = π is beyond the image)
    *_, ok = camera.unproject([np.nan, camera.cx + 1e5], [0.0, camera.cy])
    assert not ok.any()  # NaN; far beyond the image circle
    # A polynomial that turns back at θ_max: rays past it are invalid, and so are radii past
    # ρ(θ_max).
    bent = fisheye.RadialPolyCamera((300.0, 0.0, -60.0, 0.0), 639.5, 482.5, 1.0, 1280, 966)
    assert bent.theta_max == pytest.approx(math.sqrt(300.0 / 180.0))
    angle = bent.theta_max + 0.05
    _, _, ok = bent.project([math.sin(angle)], [0.0], [math.cos(angle)])
    assert not ok[0]
    *_, ok = bent.unproject([bent.cx + bent.rho_max + 1.0], [bent.cy])
    assert not ok[0]
    with pytest.raises(ValueError, match="k1"):
        fisheye.RadialPolyCamera((-1.0, 0.0, 0.0, 0.0), 0, 0, 1, 10, 10)
    with pytest.raises(ValueError, match="lacks k4"):
        fisheye.RadialPolyCamera.from_intrinsics(
            {
                "k1": 1,
                "k2": 0,
                "k3": 0,
                "cx_offset": 0,
                "cy_offset": 0,
                "aspect_ratio": 1,
                "width": 8,
                "height": 8,
            }
        )


def test_resize_scales_the_image_of_a_ray():
    camera = fisheye.load_camera(require_shared("data/fisheye/synwoodscape/FV.json"))
    half = camera.resized(640, 483)
    ray = ([0.3, -0.2], [0.1, 0.4], [0.9, 0.5])
    u, v, _ = camera.project(*ray)
    u2, v2, _ = half.project(*ray)
    np.testing.assert_allclose(u2, u * 0.5, atol=1e-9)
    np.testing.assert_allclose(v2, v * 483 / 966, atol=1e-9)


def small_setup(width=160, height=120, fov=100.0):
    pinhole = fisheye.PinholeCamera.from_fov(width, height, fov)
    camera = fisheye.default_camera(96, 128)
    rng = np.random.default_rng(0)
    img = cv2.GaussianBlur(
        (rng.random((height, width, 3)) * 255).astype(np.float32), (0, 0), 2
    ).astype(np.uint8)
    return pinhole, camera, img


def test_zero_flow_stays_zero():
    pinhole, camera, img = small_setup()
    zero = np.zeros(img.shape[:2] + (2,), np.float32)
    out = fisheye.convert_pair(img, img, zero, np.ones(img.shape[:2], bool), pinhole, camera)
    assert out.valid.sum() > 0.3 * out.valid.size
    np.testing.assert_array_equal(out.valid, out.mask)
    assert np.abs(out.flow).max() < 1e-9


def test_camera_rotation_gives_the_analytic_fisheye_flow():
    pinhole, camera, img = small_setup()
    r = fisheye.rotation_matrix(3.0, -2.0)
    ys, xs = np.mgrid[0 : pinhole.height, 0 : pinhole.width].astype(np.float64)
    rays = np.stack(
        [(xs - pinhole.cx) / pinhole.fx, (ys - pinhole.cy) / pinhole.fy, np.ones_like(xs)]
    )
    moved = np.einsum("ij,jhw->ihw", r, rays)
    pinhole_flow = np.stack(
        [
            pinhole.fx * moved[0] / moved[2] + pinhole.cx - xs,
            pinhole.fy * moved[1] / moved[2] + pinhole.cy - ys,
        ],
        axis=-1,
    )
    out = fisheye.convert_pair(img, img, pinhole_flow, np.ones(xs.shape, bool), pinhole, camera)
    us, vs = np.meshgrid(
        np.arange(camera.width, dtype=np.float64), np.arange(camera.height, dtype=np.float64)
    )
    fx, fy, fz, _ = camera.unproject(us, vs)
    rotated = np.einsum("ij,jhw->ihw", r, np.stack([fx, fy, fz]))
    pu, pv, _ = camera.project(*rotated)
    error = np.hypot(out.flow[..., 0] - (pu - us), out.flow[..., 1] - (pv - vs))[out.valid]
    # The pinhole flow of a rotation is smooth; bilinear sampling of it errs by its curvature
    # over a pixel: measured 2.3e-4 px at most here.
    assert error.max() < 1e-3


def test_flow_sampling_respects_the_mask():
    pinhole, camera, img = small_setup()
    flow = np.full(img.shape[:2] + (2,), 3.0, np.float32)
    valid = np.ones(img.shape[:2], bool)
    valid[:, : pinhole.width // 2] = False
    flow[~valid] = 1e6  # must never leak into valid output
    out = fisheye.convert_pair(img, img, flow, valid, pinhole, camera)
    assert out.valid.sum() > 0
    assert np.abs(out.flow[out.valid]).max() < 20  # a few pixels, nowhere near 1e6
    assert not out.valid[:, : camera.width // 2 - 2].any()


def test_sintel_pair_converted_warps_as_well_as_the_original():
    root = require_shared("data/sintel")
    img1 = flow_io.read_image(root / "clean/alley_1/frame_0001.png")
    img2 = flow_io.read_image(root / "clean/alley_1/frame_0002.png")
    flow = flow_io.read_flo(root / "flow/alley_1/frame_0001.flo")
    height, width = flow.shape[:2]
    pinhole = fisheye.PinholeCamera.from_fov(width, height, 90.0)
    camera = fisheye.load_camera(require_shared("data/fisheye/synwoodscape/FV.json"))  # 1280×966
    out = fisheye.convert_pair(img1, img2, flow, np.ones((height, width), bool), pinhole, camera)

    def photometric(a, b, f, valid):
        h, w = f.shape[:2]
        xs, ys = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
        mx, my = xs + f[..., 0], ys + f[..., 1]
        inside = valid & (mx >= 0) & (mx <= w - 1) & (my >= 0) & (my <= h - 1)
        warped = cv2.remap(b.astype(np.float32), mx, my, cv2.INTER_LINEAR)
        return float(np.abs(warped - a.astype(np.float32)).mean(axis=2)[inside].mean())

    original = photometric(img1, img2, flow, np.ones((height, width), bool))
    converted = photometric(out.img1, out.img2, out.flow, out.valid & out.mask)
    unmoved = photometric(out.img1, out.img2, np.zeros_like(out.flow), out.valid & out.mask)
    print(
        f"Sintel alley_1 1→2 photometric error (8-bit levels): pinhole {original:.2f}, "
        f"fisheye {converted:.2f}, fisheye without flow {unmoved:.2f}"
    )
    # Measured 2.61 / 3.64 / 9.68. Both include occlusions; the fisheye frames are resampled
    # (the 90° pinhole is shrunk ~1.5× into the lens's centre, bilinearly, so it aliases),
    # which adds interpolation error on top of the same motion: bound 1.5×. The flow must
    # explain most of the change between the frames: under half the error without it.
    assert converted < 1.5 * original
    assert converted < 0.5 * unmoved


@pytest.mark.parametrize(
    "calibration,size,fov",
    [
        ("synwoodscape/FV.json", "320x241", 100.0),
        ("kitti360/kitti360_sample.json", "300x300", 120.0),
    ],
)
def test_python_twin_matches_vkflow_fisheye_convert(tmp_path, calibration, size, fov):
    """The C++ converter (`vkflow fisheye-convert`) and this module on the same inputs."""
    import subprocess

    from training import synthetic

    binary = require_vkflow_bin()
    camera_file = require_shared(f"data/fisheye/{calibration}")
    sample = synthetic.generate(5, 1, synthetic.SceneConfig(height=150, width=200))
    flow = sample["flow"].copy()
    valid = np.ones(flow.shape[:2], bool)
    valid[40:60, 50:120] = False  # a hole, so the mask rule is exercised
    stored = flow.copy()
    stored[~valid] = 1e10
    cv2.imwrite(str(tmp_path / "a.png"), cv2.cvtColor(sample["img1"], cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(tmp_path / "b.png"), cv2.cvtColor(sample["img2"], cv2.COLOR_RGB2BGR))
    flow_io.write_flo(tmp_path / "f.flo", stored)
    out = tmp_path / "out"
    subprocess.run(
        [
            binary,
            "fisheye-convert",
            "--camera",
            str(camera_file),
            "--size",
            size,
            f"--pinhole-fov={fov}",
            str(tmp_path / "a.png"),
            str(tmp_path / "b.png"),
            str(tmp_path / "f.flo"),
            "-o",
            str(out),
        ],
        check=True,
        capture_output=True,
    )

    width, height = (int(v) for v in size.split("x"))
    camera = fisheye.load_camera(camera_file, width, height)
    pinhole = fisheye.PinholeCamera.from_fov(200, 150, fov)
    mine = fisheye.convert_pair(sample["img1"], sample["img2"], flow, valid, pinhole, camera)
    theirs_flow = flow_io.read_flo(out / "flow.flo")
    theirs_valid = cv2.imread(str(out / "valid.png"), cv2.IMREAD_GRAYSCALE) > 127
    theirs_mask = cv2.imread(str(out / "mask.png"), cv2.IMREAD_GRAYSCALE) > 127
    np.testing.assert_array_equal(theirs_mask, mine.mask)
    # The weight > 0.5 rule can flip where the weight is 0.5 up to rounding: allow 0.1 %.
    assert np.mean(theirs_valid != mine.valid) < 1e-3
    both = theirs_valid & mine.valid
    assert both.sum() > 0.2 * both.size
    # Both in double; the .flo file stores float32 (|f| < 200 px: ≤ 1.5e-5 px of rounding).
    assert np.abs(theirs_flow[both] - mine.flow[both]).max() < 3e-5
    for name, img in (("img1.png", mine.img1), ("img2.png", mine.img2)):
        theirs = cv2.cvtColor(cv2.imread(str(out / name)), cv2.COLOR_BGR2RGB).astype(int)
        difference = np.abs(theirs - img.astype(int))
        assert difference.max() <= 1 and np.mean(difference > 0) < 1e-3  # ±1 only at exact .5 ties


def test_rotated_view_has_exact_flow():
    camera = fisheye.default_camera(96, 128)
    rng = np.random.default_rng(1)
    img = cv2.GaussianBlur((rng.random((96, 128, 3)) * 255).astype(np.float32), (0, 0), 3).astype(
        np.uint8
    )
    same, zero, valid = fisheye.rotated_view(img, camera, np.eye(3))
    assert valid.mean() > 0.6
    assert np.abs(zero).max() < 1e-9
    np.testing.assert_array_equal(same[valid], img[valid])
    frame2, flow, valid = fisheye.rotated_view(img, camera, fisheye.rotation_matrix(4.0, -2.0, 1.0))
    xs, ys = np.meshgrid(np.arange(128, dtype=np.float32), np.arange(96, dtype=np.float32))
    warped = cv2.remap(
        frame2.astype(np.float32), xs + flow[..., 0], ys + flow[..., 1], cv2.INTER_LINEAR
    )
    keep = valid & cv2.erode((frame2.sum(axis=2) > 0).astype(np.uint8), np.ones((3, 3)))[
        np.clip(np.round(ys + flow[..., 1]).astype(int), 0, 95),
        np.clip(np.round(xs + flow[..., 0]).astype(int), 0, 127),
    ].astype(bool)
    error = np.abs(warped - img).mean(axis=2)[keep].mean()
    unmoved = np.abs(frame2.astype(np.float32) - img).mean(axis=2)[keep].mean()
    # Two bilinear resamplings of a smooth (σ = 3 px) 8-bit image: well under a level.
    assert error < 0.6 and unmoved > 4 * error, (error, unmoved)
