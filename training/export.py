"""Export a trained estimator to a vkflow weight file:

    python3 -m training.export CKPT -o W.safetensors [--fp16]

CKPT: a checkpoint of training.train (checkpoint.pt / final.pt), a plain state dict, or
an authors' checkpoint. Names, format and metadata are those of weights/convert.py (the
one converter); the written file is read back and checked against the checkpoint.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from .models import CHECKPOINT_ERRORS, _converter, load_training_checkpoint


def export(checkpoint: str | Path, output: str | Path, fp16: bool = False) -> str:
    convert = _converter()
    state = load_training_checkpoint(checkpoint)
    arch = convert.convert(state, str(output), Path(checkpoint).name, fp16)
    written, _ = convert.read_safetensors(str(output))
    canonical = convert.to_canonical(state)
    if set(written) != set(canonical):
        raise ValueError("exported tensor names differ from the checkpoint's")
    for name, value in canonical.items():
        expected = value.detach().cpu().numpy().astype(np.float16 if fp16 else np.float32)
        if not np.array_equal(written[name], expected):
            raise ValueError(f"exported tensor {name} differs from the checkpoint")
    return arch


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python3 -m training.export",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("checkpoint")
    parser.add_argument("-o", "--output", required=True)
    parser.add_argument("--fp16", action="store_true", help="store half-precision tensors")
    args = parser.parse_args(argv)
    try:
        arch = export(args.checkpoint, args.output, args.fp16)
    except CHECKPOINT_ERRORS as err:
        print(f"export: error: {err}", file=sys.stderr)
        return 2
    print(f"wrote {args.output} (RAFT {arch})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
