"""Seeded random RAFT weights for benchmarking (timing does not depend on the values).

    /usr/bin/python3 benchmarks/make_bench_weights.py OUTDIR

Writes OUTDIR/raft_large.safetensors and OUTDIR/raft_small.safetensors: torchvision 0.14's
randomly initialised raft_large()/raft_small(), exported with weights/convert.py.
"""

import os
import sys

import torch

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

from weights.convert import build_torchvision, convert  # noqa: E402

SEED = 7


def main(argv) -> int:
    if len(argv) != 2:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    outdir = argv[1]
    os.makedirs(outdir, exist_ok=True)
    torch.set_num_threads(1)
    for index, arch in enumerate(("large", "small")):
        seed = SEED + index
        torch.manual_seed(seed)
        model = build_torchvision(arch).eval()
        path = os.path.join(outdir, f"raft_{arch}.safetensors")
        convert(
            model.state_dict(),
            path,
            source=f"torchvision raft_{arch}, random initialisation (seed {seed})",
        )
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
