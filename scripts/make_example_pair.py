"""Makes vkflow's example image pair with exact ground-truth flow (deterministic).

    /usr/bin/python3 scripts/make_example_pair.py [OUTDIR]   (default assets/example_pair)

A textured background moves by a small similarity transform and a textured foreground square
by a larger one; frame 2 is rendered by inverse mapping, so the flow from frame 1 to frame 2
is known exactly wherever the foreground does not uncover background. Writes frame_1.png,
frame_2.png and flow.flo (pixels uncovered between the frames marked unknown).
"""

import os
import sys

import cv2
import numpy as np

WIDTH, HEIGHT = 448, 320


def texture(rng, height, width, octaves=5):
    """Multi-scale smooth noise in three channels, with a few hard-edged shapes."""
    img = np.zeros((height, width, 3), np.float32)
    for o in range(octaves):
        cell = 2 ** (o + 2)
        small = rng.random((height // cell + 2, width // cell + 2, 3)).astype(np.float32)
        img += cv2.resize(small, (width, height), interpolation=cv2.INTER_CUBIC) * (o + 1)
    img = (img - img.min()) / (img.max() - img.min())
    out = (img * 255).astype(np.uint8)
    for _ in range(25):
        colour = tuple(int(c) for c in rng.integers(0, 256, 3))
        x, y = int(rng.integers(0, width)), int(rng.integers(0, height))
        if rng.random() < 0.5:
            cv2.circle(out, (x, y), int(rng.integers(4, 24)), colour, -1)
        else:
            cv2.rectangle(
                out,
                (x, y),
                (x + int(rng.integers(6, 40)), y + int(rng.integers(6, 40))),
                colour,
                -1,
            )
    return out


def similarity(angle_deg, scale, tx, ty, cx, cy):
    """2x3 matrix mapping frame-1 points to frame-2 points."""
    a = np.deg2rad(angle_deg)
    c, s = scale * np.cos(a), scale * np.sin(a)
    return np.array([[c, -s, cx - c * cx + s * cy + tx], [s, c, cy - s * cx - c * cy + ty]])


def main():
    out_dir = (
        sys.argv[1]
        if len(sys.argv) > 1
        else os.path.join(
            os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "assets", "example_pair"
        )
    )
    os.makedirs(out_dir, exist_ok=True)
    rng = np.random.default_rng(20261212)
    background = texture(rng, HEIGHT + 64, WIDTH + 64)
    foreground = texture(rng, 120, 120)
    ys, xs = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float64)

    bg_motion = similarity(1.0, 1.01, 3.0, -1.5, WIDTH / 2, HEIGHT / 2)
    fg_motion = similarity(-4.0, 1.0, -9.0, 5.0, 210, 150)
    fg_origin = np.array([150.0, 90.0])  # top-left of the square in frame 1

    def render(bg_inv, fg_inv):
        # Inverse maps: frame pixel -> frame-1 coordinates of the surface seen there.
        bx = bg_inv[0, 0] * xs + bg_inv[0, 1] * ys + bg_inv[0, 2] + 32
        by = bg_inv[1, 0] * xs + bg_inv[1, 1] * ys + bg_inv[1, 2] + 32
        img = cv2.remap(background, bx.astype(np.float32), by.astype(np.float32), cv2.INTER_LINEAR)
        fx = fg_inv[0, 0] * xs + fg_inv[0, 1] * ys + fg_inv[0, 2] - fg_origin[0]
        fy = fg_inv[1, 0] * xs + fg_inv[1, 1] * ys + fg_inv[1, 2] - fg_origin[1]
        inside = (fx >= 0) & (fx <= 119) & (fy >= 0) & (fy <= 119)
        fg = cv2.remap(foreground, fx.astype(np.float32), fy.astype(np.float32), cv2.INTER_LINEAR)
        img[inside] = fg[inside]
        return img, inside

    identity = similarity(0, 1, 0, 0, 0, 0)
    frame1, fg1 = render(identity, identity)
    frame2, fg2 = render(cv2.invertAffineTransform(bg_motion), cv2.invertAffineTransform(fg_motion))

    def moved(m):
        return (
            m[0, 0] * xs + m[0, 1] * ys + m[0, 2] - xs,
            m[1, 0] * xs + m[1, 1] * ys + m[1, 2] - ys,
        )

    bu, bv = moved(bg_motion)
    fu, fv = moved(fg_motion)
    u = np.where(fg1, fu, bu)
    v = np.where(fg1, fv, bv)
    # Background pixels of frame 1 hidden by the foreground in frame 2 have no match.
    tx, ty = np.round(xs + bu).astype(int), np.round(ys + bv).astype(int)
    inside = (tx >= 0) & (tx < WIDTH) & (ty >= 0) & (ty < HEIGHT)
    hidden = np.zeros_like(fg1)
    hidden[inside] = fg2[ty[inside], tx[inside]]
    unknown = (~fg1) & hidden
    u[unknown] = 1e10
    v[unknown] = 1e10

    cv2.imwrite(os.path.join(out_dir, "frame_1.png"), cv2.cvtColor(frame1, cv2.COLOR_RGB2BGR))
    cv2.imwrite(os.path.join(out_dir, "frame_2.png"), cv2.cvtColor(frame2, cv2.COLOR_RGB2BGR))
    with open(os.path.join(out_dir, "flow.flo"), "wb") as f:
        np.array([202021.25], np.float32).tofile(f)
        np.array([WIDTH, HEIGHT], np.int32).tofile(f)
        np.stack([u, v], -1).astype(np.float32).tofile(f)
    print(f"wrote {out_dir}: {WIDTH}x{HEIGHT}, {unknown.sum()} unknown pixels")


if __name__ == "__main__":
    main()
