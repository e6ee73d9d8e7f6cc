"""Writes PyTorch results for the scalar reference test (tests/raft/reference_test.cpp).

Usage: torch_reference_cases.py OUT_DIR

Each array goes to OUT_DIR/<name>.f32 (raw little-endian float32, C order) and one line
"<name> <dim> <dim> ..." to OUT_DIR/manifest.txt. Inputs are drawn here, so both sides see
the same floats; the C++ test recomputes every output with the reference and compares.
"""
import os
import sys

import torch
import torch.nn.functional as F


def main(out_dir):
    torch.set_num_threads(1)
    torch.manual_seed(20240611)
    manifest = []

    def save(name, tensor):
        array = tensor.detach().to(torch.float32).contiguous().numpy()
        array.astype("<f4").tofile(os.path.join(out_dir, name + ".f32"))
        manifest.append(name + " " + " ".join(str(d) for d in array.shape))

    def uniform(*shape, lo=-1.0, hi=1.0):
        return torch.rand(*shape) * (hi - lo) + lo

    # conv2d: (name, input channel split, n, h, w, out_c, kh, kw, stride, pad_y, pad_x, bias,
    # activation). Covers concatenated inputs, per-axis padding, stride 2 with odd sizes.
    activations = {
        "none": lambda t: t,
        "relu": torch.relu,
        "sigmoid": torch.sigmoid,
        "tanh": torch.tanh,
    }
    conv_cases = [
        ("conv_concat_s2", [3, 2], 1, 9, 11, 4, 3, 3, 2, 1, 1, True, "relu"),
        ("conv_1x5", [4], 2, 6, 7, 3, 1, 5, 1, 0, 2, True, "sigmoid"),
        ("conv_stem", [3], 1, 13, 12, 5, 7, 7, 2, 3, 3, False, "tanh"),
        ("conv_5x1_concat", [2, 3, 1], 1, 8, 5, 2, 5, 1, 1, 2, 0, True, "none"),
    ]
    for (
        name,
        splits,
        n,
        h,
        w,
        out_c,
        kh,
        kw,
        stride,
        pad_y,
        pad_x,
        has_bias,
        activation,
    ) in conv_cases:
        parts = [uniform(n, c, h, w) for c in splits]
        weight = uniform(out_c, sum(splits), kh, kw, lo=-0.5, hi=0.5)
        bias = uniform(out_c) if has_bias else None
        out = F.conv2d(torch.cat(parts, dim=1), weight, bias, stride=stride, padding=(pad_y, pad_x))
        for i, part in enumerate(parts):
            save(f"{name}_in{i}", part)
        save(f"{name}_weight", weight)
        if has_bias:
            save(f"{name}_bias", bias)
        save(f"{name}_out", activations[activation](out))

    # grid_sample at pixel coordinates, normalised the way RAFT's sampler does. Coordinates
    # run past every border so that partly and fully outside taps are exercised.
    h, w, count = 5, 7, 400
    plane = uniform(1, 1, h, w)
    xs = uniform(count, lo=-2.0, hi=w + 1.0)
    ys = uniform(count, lo=-2.0, hi=h + 1.0)
    xs[:6] = torch.tensor([0.0, 6.0, -0.5, 6.5, 3.0, -1.0])
    ys[:6] = torch.tensor([0.0, 4.0, 2.0, 1.25, -0.75, 4.5])
    grid = torch.stack([2 * xs / (w - 1) - 1, 2 * ys / (h - 1) - 1], dim=-1).view(1, 1, count, 2)
    sampled = F.grid_sample(plane, grid, mode="bilinear", padding_mode="zeros", align_corners=True)
    save("grid_plane", plane)
    save("grid_x", xs)
    save("grid_y", ys)
    save("grid_out", sampled.view(count))

    # RAFT's pyramid lookup written with torch ops: volume, 3 poolings, meshgrid(dy, dx)
    # offsets added to (x, y), grid_sample per level. Checks the channel order end to end.
    c, h, w, levels, radius = 8, 12, 10, 3, 2
    fmap1, fmap2 = uniform(1, c, h, w), uniform(1, c, h, w)
    coords = torch.stack(
        torch.meshgrid(torch.arange(h), torch.arange(w), indexing="ij")[::-1], dim=0
    ).float()[None]
    coords = coords + uniform(1, 2, h, w, lo=-3.0, hi=3.0)
    volume = torch.matmul(fmap1.view(c, h * w).t(), fmap2.view(c, h * w)) / c**0.5
    volume = volume.view(h * w, 1, h, w)
    pyramid = [volume]
    for _ in range(levels - 1):
        pyramid.append(F.avg_pool2d(pyramid[-1], 2, stride=2))
    offsets = torch.linspace(-radius, radius, 2 * radius + 1)
    delta = torch.stack(torch.meshgrid(offsets, offsets, indexing="ij"), dim=-1)
    centre = coords.permute(0, 2, 3, 1).reshape(h * w, 1, 1, 2)
    looked_up = []
    for level, vol in enumerate(pyramid):
        points = centre / 2**level + delta.view(1, 2 * radius + 1, 2 * radius + 1, 2)
        lh, lw = vol.shape[-2:]
        px, py = points.split([1, 1], dim=-1)
        norm = torch.cat([2 * px / (lw - 1) - 1, 2 * py / (lh - 1) - 1], dim=-1)
        taps = F.grid_sample(vol, norm, mode="bilinear", padding_mode="zeros", align_corners=True)
        looked_up.append(taps.view(h, w, -1))
    lookup = torch.cat(looked_up, dim=-1).permute(2, 0, 1)[None]
    save("lookup_fmap1", fmap1)
    save("lookup_fmap2", fmap2)
    save("lookup_coords", coords)
    save("lookup_out", lookup)

    # Convex upsampling as RAFT writes it: unfold 8*flow, softmax over the 9 neighbours.
    n, h, w = 2, 4, 5
    flow = uniform(n, 2, h, w, lo=-4.0, hi=4.0)
    mask = uniform(n, 576, h, w, lo=-3.0, hi=3.0)
    weights = torch.softmax(mask.view(n, 1, 9, 8, 8, h, w), dim=2)
    neighbours = F.unfold(8 * flow, [3, 3], padding=1).view(n, 2, 9, 1, 1, h, w)
    up = torch.sum(weights * neighbours, dim=2).permute(0, 1, 4, 2, 5, 3)
    save("convex_flow", flow)
    save("convex_mask", mask)
    save("convex_out", up.reshape(n, 2, 8 * h, 8 * w))

    # RAFT-small's upsampling.
    flow = uniform(2, 2, 5, 6, lo=-4.0, hi=4.0)
    up = 8 * F.interpolate(flow, size=(40, 48), mode="bilinear", align_corners=True)
    save("bilinear_flow", flow)
    save("bilinear_out", up)

    with open(os.path.join(out_dir, "manifest.txt"), "w") as f:
        f.write("\n".join(manifest) + "\n")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: torch_reference_cases.py OUT_DIR")
    main(sys.argv[1])
