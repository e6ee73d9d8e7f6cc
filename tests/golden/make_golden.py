"""Golden fixtures: torchvision 0.14 RAFT with seeded random weights on synthetic image pairs.

    /usr/bin/python3 tests/golden/make_golden.py OUTDIR

Writes, for model in raft_large, raft_small:
  OUTDIR/<model>_weights.safetensors   the weights, through weights/convert.py (fp32)
  OUTDIR/<model>_<H>x<W>.safetensors   one case: inputs and torchvision's outputs
Each case holds "image1", "image2" (U8, H×W×3 RGB) and F32 tensors in torch's NCHW layout
with batch 1, all computed on 2*(x/255)-1 inputs:
  fmap1, fmap2      feature encoder outputs           1×C×h×w (h, w = padded size / 8)
  hidden0, context  tanh / relu split of the context encoder
  corr0             correlation lookup at iteration 0 1×L(2r+1)²×h×w
  flow_low_1        coords1 - coords0 after 1 iteration
  flow_low          coords1 - coords0 after all iterations
  flow_up           final full-resolution flow        1×2×H×W (cropped back to the input size)
  pad               I32 [top, bottom, left, right]: centred edge replication to a multiple of 8
Metadata: iterations, seed, model, height, width, pad, layout.
Intermediates come from hooks on torchvision's own modules: RAFT is not reimplemented here.
"""

import os
import sys

import numpy as np
import torch
import torch.nn.functional as F

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, REPO)

from weights.convert import build_torchvision, convert, write_safetensors  # noqa: E402

ITERATIONS = 12
SEED = 20240
MODELS = {"raft_large": "large", "raft_small": "small"}
# (height, width): multiples of 8, and one size that needs padding.
CASES = [(128, 160), (136, 200), (130, 197)]
SHIFT = (3, -2)  # (dx, dy) of the true motion from image1 to image2


def seeded_model(arch: str, seed: int):
    torch.manual_seed(seed)
    model = build_torchvision(arch)
    # Random eval statistics and affine for every batch norm (large context encoder only), so
    # that a loader which forgot to fold them would fail the golden test.
    generator = torch.Generator().manual_seed(seed + 1)
    for module in model.modules():
        if isinstance(module, torch.nn.BatchNorm2d):
            c = module.num_features
            module.running_mean.copy_(torch.randn(c, generator=generator) * 0.2)
            module.running_var.copy_(torch.rand(c, generator=generator) * 1.5 + 0.5)
            module.weight.data.copy_(torch.rand(c, generator=generator) + 0.5)
            module.bias.data.copy_(torch.randn(c, generator=generator) * 0.2)
    return model.eval()


def smooth_texture(rng: np.random.RandomState, height: int, width: int) -> np.ndarray:
    """Sum of bilinearly upsampled noise octaves: smooth, with detail at several scales."""
    texture = np.zeros((height, width, 3))
    for cell, weight in ((32, 0.5), (8, 0.3), (2, 0.2)):
        coarse = torch.from_numpy(rng.rand(1, 3, height // cell + 2, width // cell + 2))
        fine = F.interpolate(coarse, size=(height, width), mode="bilinear", align_corners=False)
        texture += weight * fine[0].permute(1, 2, 0).numpy()
    return texture


def image_pair(height: int, width: int, seed: int):
    rng = np.random.RandomState(seed)
    margin = 8
    canvas = smooth_texture(rng, height + 2 * margin, width + 2 * margin) * 255.0
    dx, dy = SHIFT
    # image2(x + d) = image1(x): the content moves by d.
    first = canvas[margin : margin + height, margin : margin + width]
    second = canvas[margin - dy : margin - dy + height, margin - dx : margin - dx + width]
    noisy = [
        np.clip(np.rint(img + rng.normal(0.0, 2.0, img.shape)), 0, 255).astype(np.uint8)
        for img in (first, second)
    ]
    return noisy[0], noisy[1]


def centred_pad(height: int, width: int):
    pad_h, pad_w = -height % 8, -width % 8
    return pad_h // 2, pad_h - pad_h // 2, pad_w // 2, pad_w - pad_w // 2  # top bottom left right


def to_input(image: np.ndarray, pad) -> torch.Tensor:
    x = torch.from_numpy(image).permute(2, 0, 1)[None].float()
    x = 2.0 * (x / 255.0) - 1.0
    top, bottom, left, right = pad
    return F.pad(x, (left, right, top, bottom), mode="replicate")


def run_case(model, image1: np.ndarray, image2: np.ndarray, pad):
    captured = {"flow_in": []}

    def on_features(_module, _inputs, output):
        captured["fmap1"], captured["fmap2"] = torch.chunk(output, 2, dim=0)

    def on_context(_module, _inputs, output):
        hidden_size = model.update_block.hidden_state_size
        hidden, context = torch.split(output, [hidden_size, output.shape[1] - hidden_size], dim=1)
        captured["hidden0"], captured["context"] = torch.tanh(hidden), F.relu(context)

    def on_update(_module, inputs):
        _hidden, _context, corr_features, flow = inputs
        captured.setdefault("corr0", corr_features)
        captured["flow_in"].append(flow)

    hooks = [
        model.feature_encoder.register_forward_hook(on_features),
        model.context_encoder.register_forward_hook(on_context),
        model.update_block.register_forward_pre_hook(on_update),
    ]
    try:
        with torch.no_grad():
            # One extra iteration exposes coords1 - coords0 after ITERATIONS updates, exactly as
            # torchvision computes it, as the next iteration's flow input.
            predictions = model(
                to_input(image1, pad), to_input(image2, pad), num_flow_updates=ITERATIONS + 1
            )
    finally:
        for hook in hooks:
            hook.remove()

    top, bottom, left, right = pad
    flow_up = predictions[ITERATIONS - 1]
    flow_up = flow_up[:, :, top : flow_up.shape[2] - bottom, left : flow_up.shape[3] - right]
    outputs = {name: captured[name] for name in ("fmap1", "fmap2", "hidden0", "context", "corr0")}
    outputs["flow_low_1"] = captured["flow_in"][1]
    outputs["flow_low"] = captured["flow_in"][ITERATIONS]
    outputs["flow_up"] = flow_up
    return {name: t.contiguous().numpy().astype(np.float32) for name, t in outputs.items()}


def main(argv) -> int:
    if len(argv) != 2:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    outdir = argv[1]
    os.makedirs(outdir, exist_ok=True)
    torch.set_num_threads(1)
    for index, (name, arch) in enumerate(MODELS.items()):
        model_seed = SEED + 10 * index
        model = seeded_model(arch, model_seed)
        state = {k: v for k, v in model.state_dict().items()}
        convert(
            state,
            os.path.join(outdir, f"{name}_weights.safetensors"),
            source=f"torchvision {name}, seeded random weights (seed {model_seed})",
        )
        for case_index, (height, width) in enumerate(CASES):
            image_seed = SEED + 100 * (case_index + 1)
            image1, image2 = image_pair(height, width, image_seed)
            pad = centred_pad(height, width)
            tensors = run_case(model, image1, image2, pad)
            tensors["image1"], tensors["image2"] = image1, image2
            tensors["pad"] = np.array(pad, dtype=np.int32)
            metadata = {
                "format": "vkflow-golden",
                "model": name,
                "iterations": str(ITERATIONS),
                "seed": str(model_seed),
                "image_seed": str(image_seed),
                "height": str(height),
                "width": str(width),
                "pad": ",".join(str(p) for p in pad),
                "shift": f"{SHIFT[0]},{SHIFT[1]}",
                "layout": "images HxWx3 RGB uint8; outputs NCHW float32, batch 1",
            }
            path = os.path.join(outdir, f"{name}_{height}x{width}.safetensors")
            write_safetensors(path, tensors, metadata)
            print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
