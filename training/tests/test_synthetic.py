"""The procedural generator: exact flow (warping), occlusion, statistics, determinism."""

import cv2
import numpy as np
import pytest

from training import fisheye, flow_io, synthetic

from .conftest import require_shared


def warp_error(scene, flow):
    """Mean |I1(p) − I2(p + f(p))| (in [0, 1]) over non-occluded pixels whose destination's
    2×2 bilinear neighbourhood shows the same layer (interpolation across a layer edge
    mixes two surfaces, which no flow can undo)."""
    height, width = flow.shape[:2]
    xs, ys = np.meshgrid(np.arange(width, dtype=np.float32), np.arange(height, dtype=np.float32))
    mx, my = xs + flow[..., 0], ys + flow[..., 1]
    warped = cv2.remap(scene.img2.astype(np.float32) / 255, mx, my, cv2.INTER_LINEAR)
    x0 = np.clip(np.floor(mx).astype(int), 0, width - 2)
    y0 = np.clip(np.floor(my).astype(int), 0, height - 2)
    same = np.ones((height, width), bool)
    for dy in (0, 1):
        for dx in (0, 1):
            same &= scene.layer2[y0 + dy, x0 + dx] == scene.layer1
    keep = ~scene.occlusion & same
    return float(
        np.abs(warped - scene.img1.astype(np.float32) / 255).mean(axis=2)[keep].mean()
    ), float(keep.mean())


def render(index, **overrides):
    cfg = synthetic.SceneConfig(**{"height": 192, "width": 256, **overrides})
    layers = synthetic.make_scene(synthetic.scene_rng(0, index), cfg)
    return layers, synthetic.render(layers, cfg.height, cfg.width)


def test_warping_frame2_by_the_flow_reproduces_frame1():
    # Smooth textures (σ = 1.5 px): what remains is bilinear interpolation of an 8-bit image,
    # measured 0.001–0.004; a flow wrong by 1 px costs several times more.
    for index in range(4):
        _, scene = render(index, texture_blur=1.5, grain=0.0)
        error, kept = warp_error(scene, scene.flow)
        shifted, _ = warp_error(scene, scene.flow + np.float32([1.0, 0.0]))
        assert kept > 0.6
        assert error < 0.006, f"scene {index}: warp error {error:.4f}"
        assert (
            shifted > 2 * error + 0.004
        ), f"scene {index}: a 1 px error is not visible ({shifted:.4f} vs {error:.4f})"


def test_warping_the_default_textures():
    # The training textures carry pixel-level grain and sharp drawn edges, so interpolation
    # error is larger (measured 0.008–0.031); stated bound 0.04, and the 1 px control still
    # has to be clearly worse.
    for index in range(4):
        _, scene = render(index)
        error, _ = warp_error(scene, scene.flow)
        shifted, _ = warp_error(scene, scene.flow + np.float32([1.0, 0.0]))
        assert error < 0.04 and shifted > 1.3 * error


def test_frame2_inverse_is_exact():
    layers, _ = render(5)
    ys, xs = np.mgrid[0:192, 0:256].astype(np.float64)
    for layer in layers:
        qx, qy = layer.to_texture_frame2(xs, ys)
        px, py = layer.to_screen_frame2(qx, qy)
        assert np.abs(px - xs).max() < 1e-5 and np.abs(py - ys).max() < 1e-5


def test_road_scenes_are_exact_and_expand_towards_the_bottom():
    # A ground plane seen by a camera driving over it: warping by the flow reproduces frame 1
    # as for the affine layers (same bound), the homography's inverse is exact, and the
    # ground's vertical motion grows from the horizon to the bottom row.
    growing = 0
    for index in range(6):
        layers, scene = render(index, road_prob=1.0, texture_blur=1.5, grain=0.0)
        ground = layers[1]
        assert ground.homography is not None and ground.shape == {"kind": "ground"}
        error, kept = warp_error(scene, scene.flow)
        shifted, _ = warp_error(scene, scene.flow + np.float32([1.0, 0.0]))
        assert kept > 0.5 and error < 0.006 and shifted > 2 * error + 0.004, index
        ys, xs = np.mgrid[0:192, 0:256].astype(np.float64)
        qx, qy = ground.to_texture_frame2(xs, ys)
        inside = ground.inside(qx, qy)
        px, py = ground.to_screen_frame2(qx[inside], qy[inside])
        assert inside.mean() > 0.3
        assert np.abs(px - xs[inside]).max() < 1e-6 and np.abs(py - ys[inside]).max() < 1e-6
        on_ground = scene.layer1 == 1
        assert not on_ground[: int(ground.c1[1])].any()  # nothing of it above the horizon
        rows = np.flatnonzero(on_ground.any(axis=1))
        near, far_rows = rows[: len(rows) // 4], rows[-len(rows) // 4 :]
        v = scene.flow[..., 1]
        growing += abs(v[far_rows][on_ground[far_rows]].mean()) > abs(
            v[near][on_ground[near]].mean()
        )
    assert growing >= 5


def test_occlusion_is_where_the_destination_is_hidden_or_leaves():
    for index in range(3):
        _, scene = render(index)
        height, width = scene.flow.shape[:2]
        tx = np.arange(width)[None, :] + scene.flow[..., 0]
        ty = np.arange(height)[:, None] + scene.flow[..., 1]
        leaving = (tx < 0) | (tx > width - 1) | (ty < 0) | (ty > height - 1)
        assert scene.occlusion[leaving].all()
        # Independent of the analytic test: the layers rendered in frame 2 around the
        # destination. All four neighbours show the pixel's own layer: visible; all four show
        # one higher layer: occluded. Thin slivers between pixel centres may disagree.
        x0 = np.clip(np.floor(tx).astype(int), 0, width - 2)
        y0 = np.clip(np.floor(ty).astype(int), 0, height - 2)
        around = np.stack([scene.layer2[y0 + dy, x0 + dx] for dy in (0, 1) for dx in (0, 1)])
        uniform = (around == around[0]).all(axis=0) & ~leaving
        own = uniform & (around[0] == scene.layer1)
        higher = uniform & (around[0] > scene.layer1)
        assert own.sum() > 1000 and higher.sum() > 50
        assert np.mean(~scene.occlusion[own]) > 0.995
        assert np.mean(scene.occlusion[higher]) > 0.995


def test_statistics_at_512_px_width():
    magnitudes, maxima, occluded = [], [], []
    for index in range(16):
        sample = synthetic.generate(0, index, synthetic.SceneConfig(height=384, width=512))
        mag = np.hypot(sample["flow"][..., 0], sample["flow"][..., 1])
        magnitudes.append(mag[::4, ::4].ravel())
        maxima.append(mag.max())
        occluded.append(sample["occlusion"].mean())
    magnitudes = np.concatenate(magnitudes)
    print("max |f| per scene", np.round(maxima, 1), "occlusion", np.round(occluded, 3))
    assert max(maxima) >= 100.0  # large displacements exist ...
    assert np.mean(np.array(maxima) >= 100) >= 0.2  # ... in a fifth of the scenes at least
    assert 0.01 <= np.mean(magnitudes < 1.0) <= 0.3  # sub-pixel motion exists
    assert 2.0 <= np.median(magnitudes) <= 40.0
    assert 0.03 <= np.mean(occluded) <= 0.35 and max(occluded) <= 0.6


def test_same_seed_same_bytes_and_other_seed_differs():
    cfg = synthetic.SceneConfig(height=96, width=128)
    a, b = synthetic.generate(3, 5, cfg), synthetic.generate(3, 5, cfg)
    for key in ("img1", "img2", "flow", "occlusion"):
        assert np.asarray(a[key]).tobytes() == np.asarray(b[key]).tobytes()
    assert synthetic.generate(4, 5, cfg)["img1"].tobytes() != a["img1"].tobytes()


def test_variants():
    cfg = synthetic.SceneConfig(height=96, width=128)
    pinhole = synthetic.generate(1, 0, cfg)
    dark = synthetic.generate(1, 0, cfg, "lowlight")
    np.testing.assert_array_equal(dark["flow"], pinhole["flow"])
    # Darkened, noised at the dark level and re-amplified: a night frame after the camera's gain.
    assert np.abs(dark["img1"].astype(float) - pinhole["img1"]).mean() > 3.0
    fish = synthetic.generate(1, 0, cfg, "fisheye")
    assert fish["img1"].shape == (96, 128, 3)
    assert 0.3 < fish["valid"].mean() < 0.95  # the image circle sees the pinhole scene
    assert (fish["flow"][~fish["valid"]] == 0).all()
    with pytest.raises(ValueError):
        synthetic.generate(1, 0, cfg, "infrared")


def test_cli_writes_chairs_layout(tmp_path):
    assert (
        synthetic.main(["--out", str(tmp_path), "--count", "2", "--size", "64x96", "--seed", "2"])
        == 0
    )
    flow = flow_io.read_flo(tmp_path / "00001_flow.flo")
    assert flow.shape == (64, 96, 2)
    np.testing.assert_array_equal(
        flow, synthetic.generate(2, 1, synthetic.SceneConfig(height=64, width=96))["flow"]
    )
    assert cv2.imread(str(tmp_path / "00000_img1.ppm")).shape == (64, 96, 3)
    assert synthetic.main(["--out", str(tmp_path), "--size", "big"]) == 2


def test_dataset_feeds_the_trainer():
    from training import augment

    ds = synthetic.SyntheticFlow(
        count=10,
        size=(96, 128),
        transform=augment.augmentor_for(False, (64, 96), resize_prob=0.0),
        seed=1,
    )
    item = ds[(3, 17)]
    assert item["img1"].shape == (3, 64, 96) and item["flow"].shape == (2, 64, 96)
    assert float(item["valid"].mean()) == 1.0


def test_dataset_cameras_take_turns_for_the_fisheye_variant():
    calibrations = [
        str(require_shared(f"data/fisheye/synwoodscape/{c}.json")) for c in ("FV", "MVL")
    ]
    ds = synthetic.SyntheticFlow(
        count=4, size=(96, 128), variant="fisheye", scene_seed=2, cameras=calibrations
    )
    cfg = synthetic.SceneConfig(height=96, width=128)
    for index, calib in ((0, calibrations[0]), (1, calibrations[1]), (2, calibrations[0])):
        expected = synthetic.generate(
            2, index, cfg, "fisheye", fisheye_camera=fisheye.load_camera(calib, 128, 96)
        )
        sample = ds.load(index)
        np.testing.assert_array_equal(sample["img1"], expected["img1"])
        np.testing.assert_array_equal(sample["valid"], expected["valid"])
    # The SynWoodScape lenses are not the generic one: the image circles differ.
    generic = synthetic.generate(2, 0, cfg, "fisheye")
    assert (generic["valid"] != ds.load(0)["valid"]).mean() > 0.01
    with pytest.raises(ValueError):
        synthetic.SyntheticFlow(variant="pinhole", cameras=calibrations)
