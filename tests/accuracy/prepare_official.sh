#!/usr/bin/env bash
# ctest fixture: converts the official RAFT-small checkpoint from the shared data and computes
# torchvision's flow on Sintel clean alley_1 2->3 with it. Without the shared data it does
# nothing (the tests that need it skip) unless CI=true, where it fails.
#   prepare_official.sh PYTHON OUTDIR
set -euo pipefail
python=$1
out=$2
here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/../.." && pwd)
shared=${VKFLOW_SHARED:-$repo/../shared}
checkpoint=$shared/weights/raft-small.pth
if [ ! -f "$checkpoint" ]; then
  if [ "${CI:-}" = "true" ]; then
    echo "missing $checkpoint" >&2
    exit 1
  fi
  echo "no shared data: official-weight tests will skip"
  exit 0
fi
mkdir -p "$out"
cd "$repo"
weights=$out/raft-small.safetensors
alley=$shared/data/sintel/clean/alley_1
flow=$out/torchvision_sintel_clean_alley_1_2-3.flo
# The outputs are kept in a reused build tree only while everything they are made from is
# unchanged: the checkpoint, the converter, the flow script, this script, the two frames and
# the Python that runs them. Any change regenerates both; the stamp is written last, so a run
# that failed half way regenerates too.
stamp=$out/inputs.sha256
inputs=("$checkpoint" weights/convert.py tests/accuracy/torchvision_flow.py
  tests/accuracy/prepare_official.sh "$alley/frame_0002.png" "$alley/frame_0003.png")
wanted=$( (sha256sum "${inputs[@]}" | sed "s|$shared/||" && "$python" --version) 2>&1)
if [ -f "$weights" ] && [ -f "$flow" ] && [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$wanted" ]; then
  echo "official outputs up to date ($stamp)"
  exit 0
fi
rm -f "$stamp" "$weights" "$flow"
"$python" -m weights.convert "$checkpoint" -o "$weights"
OMP_NUM_THREADS=1 "$python" tests/accuracy/torchvision_flow.py "$weights" \
  "$alley/frame_0002.png" "$alley/frame_0003.png" "$flow" --iters 32
printf '%s\n' "$wanted" >"$stamp"
