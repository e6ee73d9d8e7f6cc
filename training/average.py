"""Average the weights of several checkpoints of one architecture (a "model soup"):

    python3 -m training.average OUT.pt CKPT CKPT [CKPT ...] [--weights W,W,...]

Each CKPT is a checkpoint of training.train (checkpoint.pt / final.pt) or a plain state dict.
Floating-point tensors are averaged in float64 and stored in their own type; integer buffers
(batch norm's counters) are taken from the first checkpoint. --weights gives each checkpoint
its share (normalised to sum 1; default: equal shares). OUT.pt is a checkpoint that
training.export and model.init={"checkpoint": ...} read. Fine-tunes of one parent average
into a model between them; whether it beats each of them is for the evaluation to say.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

from .models import CHECKPOINT_ERRORS, load_training_checkpoint


def average(
    checkpoints: list[str | Path], weights: list[float] | None = None
) -> dict[str, torch.Tensor]:
    if len(checkpoints) < 2:
        raise ValueError("averaging needs at least two checkpoints")
    weights = weights or [1.0] * len(checkpoints)
    if len(weights) != len(checkpoints) or min(weights) < 0 or sum(weights) <= 0:
        raise ValueError("--weights needs one non-negative share per checkpoint, not all zero")
    total_weight = sum(weights)
    shares = [w / total_weight for w in weights]
    states = [load_training_checkpoint(path) for path in checkpoints]
    names = set(states[0])
    for path, state in zip(checkpoints[1:], states[1:]):
        if set(state) != names:
            raise ValueError(f"{path} holds other tensors than {checkpoints[0]}")
    result = {}
    for name, first in states[0].items():
        if any(state[name].shape != first.shape for state in states):
            raise ValueError(f"tensor {name} differs in shape between the checkpoints")
        if first.is_floating_point():
            total = sum(share * state[name].double() for share, state in zip(shares, states))
            result[name] = total.to(first.dtype)
        else:
            result[name] = first.clone()
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python3 -m training.average",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("output")
    parser.add_argument("checkpoints", nargs="+")
    parser.add_argument("--weights", help="comma-separated shares, one per checkpoint")
    args = parser.parse_args(argv)
    try:
        weights = [float(w) for w in args.weights.split(",")] if args.weights else None
        state = average(args.checkpoints, weights)
        torch.save({"model": state, "step": 0, "averaged": args.checkpoints}, args.output)
    except CHECKPOINT_ERRORS as err:
        print(f"average: error: {err}", file=sys.stderr)
        return 2
    kind = "weighted mean" if args.weights else "mean"
    print(f"wrote {args.output} (the {kind} of {len(args.checkpoints)} checkpoints)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
