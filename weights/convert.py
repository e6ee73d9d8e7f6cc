"""Convert RAFT checkpoints to vkflow's safetensors weight files.

Inputs: the RAFT authors' checkpoints (keys ``module.fnet.conv1.weight`` ...; old pickle
format is fine), torchvision state dicts, or a whole pickled torchvision RAFT module.
Output: one safetensors file with torchvision 0.14's state_dict names (without
``num_batches_tracked``), batch norm un-folded, and ``__metadata__``
{"format": "vkflow-raft", "arch": "large"|"small", "source": ...}.

    python3 -m weights.convert raft-small.pth raft_small.safetensors [--fp16] [--verify]

The safetensors reader and writer are plain numpy + struct so that nothing beyond the
system's torch is needed; the trainer imports ``authors_to_canonical`` and
``write_safetensors`` from here.
"""

import argparse
import json
import os
import re
import struct
import sys
from typing import TYPE_CHECKING, Dict, Mapping, Optional, Tuple

import numpy as np

if TYPE_CHECKING:  # torch is imported where it is used, so the numpy-only paths run without it
    import torch

FORMAT_NAME = "vkflow-raft"

# --- safetensors ------------------------------------------------------------------------

_NUMPY_TO_DTYPE = {
    np.dtype("float64"): "F64",
    np.dtype("float32"): "F32",
    np.dtype("float16"): "F16",
    np.dtype("int64"): "I64",
    np.dtype("int32"): "I32",
    np.dtype("int16"): "I16",
    np.dtype("int8"): "I8",
    np.dtype("uint8"): "U8",
    np.dtype("bool"): "BOOL",
}
_DTYPE_TO_NUMPY = {name: dtype for dtype, name in _NUMPY_TO_DTYPE.items()}


def write_safetensors(
    path: str, tensors: Mapping[str, np.ndarray], metadata: Optional[Mapping[str, str]] = None
) -> None:
    """Write numpy arrays (little-endian, C order) and a string->string metadata map."""
    header = {}
    if metadata:
        header["__metadata__"] = {str(k): str(v) for k, v in metadata.items()}
    blobs = []
    offset = 0
    for name in sorted(tensors):
        array = np.ascontiguousarray(tensors[name])
        if array.dtype not in _NUMPY_TO_DTYPE:
            raise ValueError(f"tensor {name!r}: dtype {array.dtype} has no safetensors name")
        blob = array.astype(array.dtype.newbyteorder("<"), copy=False).tobytes()
        header[name] = {
            "dtype": _NUMPY_TO_DTYPE[array.dtype],
            "shape": list(array.shape),
            "data_offsets": [offset, offset + len(blob)],
        }
        blobs.append(blob)
        offset += len(blob)
    text = json.dumps(header, separators=(",", ":")).encode("utf-8")
    text += b" " * (-len(text) % 8)  # keeps the data section 8-byte aligned
    with open(path, "wb") as out:
        out.write(struct.pack("<Q", len(text)))
        out.write(text)
        for blob in blobs:
            out.write(blob)


def read_safetensors(path: str) -> Tuple[Dict[str, np.ndarray], Dict[str, str]]:
    """Read a safetensors file into (name -> numpy array, metadata)."""
    with open(path, "rb") as f:
        data = f.read()
    if len(data) < 8:
        raise ValueError(f"{path}: shorter than the 8-byte header length")
    (header_length,) = struct.unpack("<Q", data[:8])
    if header_length > len(data) - 8:
        raise ValueError(f"{path}: header length {header_length} runs past the end of the file")
    header = json.loads(data[8 : 8 + header_length])
    metadata = header.pop("__metadata__", {})
    body = memoryview(data)[8 + header_length :]
    tensors = {}
    for name, entry in header.items():
        begin, end = entry["data_offsets"]
        if not 0 <= begin <= end <= len(body):
            raise ValueError(f"{path}: tensor {name!r} has data_offsets out of range")
        dtype = _DTYPE_TO_NUMPY[entry["dtype"]].newbyteorder("<")
        tensors[name] = np.frombuffer(body[begin:end], dtype=dtype).reshape(entry["shape"]).copy()
    return tensors, metadata


# --- names ------------------------------------------------------------------------------

_ENCODERS = r"(feature_encoder|context_encoder)"

# The authors' module names -> torchvision's, applied in order after "fnet"/"cnet" are
# renamed; each rule rewrites a key's module path (the part before the parameter name).
_AUTHORS_RULES = [
    (r"^fnet\.", "feature_encoder."),
    (r"^cnet\.", "context_encoder."),
    # encoder stem and head
    (rf"^{_ENCODERS}\.conv1\.", r"\1.convnormrelu.0."),
    (rf"^{_ENCODERS}\.norm1\.", r"\1.convnormrelu.1."),
    (rf"^{_ENCODERS}\.conv2\.", r"\1.conv."),
    # residual / bottleneck blocks: convN + normN become one Conv2dNormActivation each
    (rf"^{_ENCODERS}\.(layer\d\.\d)\.conv(\d)\.", r"\1.\2.convnormrelu\3.0."),
    (rf"^{_ENCODERS}\.(layer\d\.\d)\.norm(\d)\.", r"\1.\2.convnormrelu\3.1."),
    # motion encoder
    (r"^update_block\.encoder\.convc(\d)\.", r"update_block.motion_encoder.convcorr\1.0."),
    (r"^update_block\.encoder\.convf(\d)\.", r"update_block.motion_encoder.convflow\1.0."),
    (r"^update_block\.encoder\.conv\.", r"update_block.motion_encoder.conv.0."),
    # GRU: separable (convz1 ... convq2) or a single 3x3 (convz, convr, convq)
    (r"^update_block\.gru\.conv([zrq])(\d)\.", r"update_block.recurrent_block.convgru\2.conv\1."),
    (r"^update_block\.gru\.conv([zrq])\.", r"update_block.recurrent_block.convgru1.conv\1."),
    # mask head: Sequential(conv, ReLU, conv)
    (r"^update_block\.mask\.0\.", "mask_predictor.convrelu.0."),
    (r"^update_block\.mask\.2\.", "mask_predictor.conv."),
]

_CANONICAL_ROOTS = ("feature_encoder.", "context_encoder.", "update_block.", "mask_predictor.")


def _is_skip_norm_alias(authors_key: str, keys) -> bool:
    """The authors' large ResidualBlock registers its skip norm as both norm3 and
    downsample.1; norm3 is then the alias (small blocks use norm3 after conv3)."""
    match = re.match(r"^(.*\.layer\d\.\d)\.norm3\.(.*)$", authors_key)
    return bool(match) and f"{match.group(1)}.downsample.1.{match.group(2)}" in keys


def authors_to_canonical(state_dict: Mapping[str, "torch.Tensor"]) -> Dict[str, "torch.Tensor"]:
    """Rename a RAFT authors' state dict (with or without ``module.``) to torchvision names.

    Drops ``num_batches_tracked``; checks that the duplicated skip norms (norm3 and
    downsample.1) are equal and keeps one. Raises ValueError on anything unrecognised.
    """
    stripped = {}
    for key, value in state_dict.items():
        stripped[key[len("module.") :] if key.startswith("module.") else key] = value
    canonical = {}
    for key, value in stripped.items():
        if key.endswith("num_batches_tracked"):
            continue
        if _is_skip_norm_alias(key, stripped):
            twin = re.sub(r"\.norm3\.", ".downsample.1.", key)
            if not _tensors_equal(value, stripped[twin]):
                raise ValueError(
                    f"{key} and its alias {twin} differ; the checkpoint is inconsistent"
                )
            continue
        name = key
        for pattern, replacement in _AUTHORS_RULES:
            name = re.sub(pattern, replacement, name)
        if not name.startswith(_CANONICAL_ROOTS):
            raise ValueError(f"unrecognised tensor {key!r} in a RAFT authors' checkpoint")
        if name in canonical:
            raise ValueError(f"two tensors map to {name!r}")
        canonical[name] = value
    return canonical


def _tensors_equal(a, b) -> bool:
    return tuple(a.shape) == tuple(b.shape) and bool((a == b).all())


def to_canonical(state_dict: Mapping[str, "torch.Tensor"]) -> Dict[str, "torch.Tensor"]:
    """Authors' or torchvision names -> canonical torchvision names (no num_batches_tracked)."""
    keys = [k[len("module.") :] if k.startswith("module.") else k for k in state_dict]
    if keys and all(k.startswith(_CANONICAL_ROOTS) for k in keys):
        return {
            k: v for k, v in zip(keys, state_dict.values()) if not k.endswith("num_batches_tracked")
        }
    return authors_to_canonical(state_dict)


def detect_arch(canonical: Mapping[str, "torch.Tensor"]) -> str:
    """'large' or 'small', from the feature encoder stem's width (64 vs 32)."""
    stem = canonical.get("feature_encoder.convnormrelu.0.weight")
    if stem is None:
        raise ValueError("not a RAFT checkpoint: no feature encoder stem")
    widths = {64: "large", 32: "small"}
    if stem.shape[0] not in widths:
        raise ValueError(f"unknown RAFT variant: stem has {stem.shape[0]} channels")
    return widths[stem.shape[0]]


# --- torch side -------------------------------------------------------------------------


def load_checkpoint(path: str) -> Dict[str, "torch.Tensor"]:
    """A state dict from a .pth: a plain state dict, a {'state_dict'|'model': ...} wrapper or
    a whole pickled module."""
    import torch

    obj = torch.load(path, map_location="cpu")
    if isinstance(obj, torch.nn.Module):
        return obj.state_dict()
    if isinstance(obj, dict):
        for wrapper in ("state_dict", "model"):
            if wrapper in obj and isinstance(obj[wrapper], dict):
                return obj[wrapper]
        return obj
    raise ValueError(f"{path}: not a state dict or module ({type(obj).__name__})")


def build_torchvision(arch: str):
    from torchvision.models.optical_flow import raft_large, raft_small

    return (raft_large if arch == "large" else raft_small)(weights=None, progress=False)


def load_into_torchvision(canonical: Mapping[str, object], arch: Optional[str] = None):
    """A torchvision RAFT in eval mode holding `canonical` (torch tensors or numpy arrays);
    strict=True, so any missing or unexpected name raises."""
    import torch

    arch = arch or detect_arch(canonical)
    model = build_torchvision(arch)
    state = {
        k: torch.as_tensor(np.asarray(v)).float() if isinstance(v, np.ndarray) else v.float()
        for k, v in canonical.items()
    }
    # torchvision's BN buffers include num_batches_tracked; it is unused in eval mode.
    for key, value in model.state_dict().items():
        if key.endswith("num_batches_tracked"):
            state.setdefault(key, value)
    model.load_state_dict(state, strict=True)
    return model.eval()


def canonical_arrays(canonical: Mapping[str, "torch.Tensor"], fp16: bool) -> Dict[str, np.ndarray]:
    dtype = np.float16 if fp16 else np.float32
    return {k: v.detach().cpu().numpy().astype(dtype) for k, v in canonical.items()}


def convert(
    state_dict: Mapping[str, "torch.Tensor"], output: str, source: str, fp16: bool = False
) -> str:
    """Write `state_dict` (any accepted naming) as a vkflow weight file; returns the arch."""
    canonical = to_canonical(state_dict)
    arch = detect_arch(canonical)
    load_into_torchvision(canonical, arch)  # proves the names and shapes are torchvision's
    metadata = {"format": FORMAT_NAME, "arch": arch, "source": source}
    write_safetensors(output, canonical_arrays(canonical, fp16), metadata)
    return arch


def convert_file(input_path: str, output: str, fp16: bool = False) -> str:
    return convert(load_checkpoint(input_path), output, os.path.basename(input_path), fp16)


def random_image_pair(height: int, width: int, seed: int = 0, shift=(3, 2)):
    """A smooth random texture and a copy shifted by `shift` (dx, dy) pixels, normalised to
    [-1, 1]. Pure noise has no correspondence for RAFT to find, so there tiny weight changes
    (fp16) move the flow by tens of pixels; a smooth texture with a true motion is well posed."""
    import torch
    import torch.nn.functional as F

    generator = torch.Generator().manual_seed(seed)
    dx, dy = shift
    coarse = torch.rand(1, 3, height // 8 + 4, width // 8 + 4, generator=generator)
    texture = F.interpolate(coarse, scale_factor=8, mode="bicubic", align_corners=False)
    texture = texture.clamp(0, 1) * 2 - 1
    margin = 8
    image1 = texture[:, :, margin : margin + height, margin : margin + width]
    image2 = texture[:, :, margin - dy : margin - dy + height, margin - dx : margin - dx + width]
    return image1.contiguous(), image2.contiguous()


def compare_flows(
    state_dict: Mapping[str, "torch.Tensor"],
    converted: str,
    height: int = 128,
    width: int = 160,
    iterations: int = 12,
    seed: int = 0,
) -> float:
    """Max |flow difference| between torchvision holding the original tensors and holding the
    tensors read back from the converted file, on one random image pair."""
    import torch

    canonical = to_canonical(state_dict)
    reference = load_into_torchvision(canonical)
    tensors, _ = read_safetensors(converted)
    reloaded = load_into_torchvision(tensors)
    image1, image2 = random_image_pair(height, width, seed)
    with torch.no_grad():
        expected = reference(image1, image2, num_flow_updates=iterations)[-1]
        actual = reloaded(image1, image2, num_flow_updates=iterations)[-1]
    return float((expected - actual).abs().max())


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("input", help="RAFT checkpoint (.pth): authors' or torchvision")
    parser.add_argument("output", nargs="?", help="the vkflow .safetensors file to write")
    parser.add_argument(
        "-o",
        "--output",
        dest="output_option",
        metavar="OUTPUT",
        help="the same as the positional OUTPUT",
    )
    parser.add_argument("--fp16", action="store_true", help="store tensors as float16")
    parser.add_argument(
        "--verify",
        action="store_true",
        help="run the original and the converted weights on a random pair and " "compare the flows",
    )
    args = parser.parse_args(argv)
    args.output = args.output or args.output_option
    if not args.output:
        parser.error("an output file is required (OUTPUT or -o OUTPUT)")

    import torch

    torch.set_num_threads(1)
    state_dict = load_checkpoint(args.input)
    arch = convert(state_dict, args.output, os.path.basename(args.input), args.fp16)
    print(f"wrote {args.output}: RAFT-{arch}{' fp16' if args.fp16 else ''}")
    if args.verify:
        difference = compare_flows(state_dict, args.output)
        # fp32 stores the same bits, so the flows must match exactly. fp16 rounds each weight
        # by up to 2^-11 relative; on the smooth shifted pair that moves the flow ~1e-3 px
        # (official RAFT-small), so 0.05 px leaves room for other weights and still catches
        # a wrong mapping (which moves it by pixels).
        tolerance = 0.05 if args.fp16 else 0.0
        print(f"verify: max |flow difference| = {difference:.3g} px (tolerance {tolerance})")
        if difference > tolerance:
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
