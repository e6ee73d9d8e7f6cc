#!/usr/bin/env bash
# RAFT at WoodScape's native 1280x966 on the shared real fisheye images.
#
#   scripts/fisheye_native.sh [OUTDIR] WEIGHTS.safetensors [MORE_WEIGHTS ...]
#
# For each camera image (WoodScape front, SynWoodScape front and left) a second frame is made
# by turning the camera 2 deg in yaw and 1 deg in pitch (training.fisheye: exact flow), then
# every weights file estimates the flow at full resolution with on-the-fly correlation inside
# a 1.5 GiB device-memory budget (--memory-budget 1536; RAFT-small peaks at 1.2 GiB), writing the
# EPE against the exact flow. OUTDIR defaults to build/fisheye_native.
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
shared="${VKFLOW_SHARED:-$repo/../shared}"
out="${1:-$repo/build/fisheye_native}"
shift || true
[ $# -ge 1 ] || { echo "usage: $0 [OUTDIR] WEIGHTS [WEIGHTS ...]" >&2; exit 2; }
vkflow="${VKFLOW_BIN:-$repo/build/cli/vkflow}"
py=/usr/bin/python3
cd "$repo"
mkdir -p "$out"
cameras=(
  "woodscape_front woodscape/front.jpg woodscape/front.json"
  "synwoodscape_front synwoodscape/front.png synwoodscape/FV.json"
  "synwoodscape_left synwoodscape/left.png synwoodscape/MVL.json"
)
for entry in "${cameras[@]}"; do
  read -r name image calib <<<"$entry"
  pair="$out/$name"
  "$py" -m training.fisheye "$shared/data/fisheye/$image" --camera "$shared/data/fisheye/$calib" \
    --yaw 2 --pitch 1 -o "$pair"
  for weights in "$@"; do
    label=$(basename "${weights%.safetensors}")
    "$vkflow" flow "$pair/frame_1.png" "$pair/frame_2.png" --weights "$weights" --iters 12 \
      --corr onthefly --memory-budget 1536 -o "$pair/$label.flo" --figure "$pair/${label}_figure.png" \
      --timing | tail -1
    "$py" - "$pair/flow.flo" "$pair/$label.flo" "$name" "$label" <<'PY'
import sys
import numpy as np
sys.path.insert(0, ".")
from training import flow_io, losses
gt, est = flow_io.read_flo(sys.argv[1]), flow_io.read_flo(sys.argv[2])
valid = flow_io.flo_valid(gt)
gt[~valid] = 0
m = losses.flow_metrics_hw(est, gt, valid)
print(f"{sys.argv[3]} {sys.argv[4]}: EPE {m['epe']:.3f} px over {valid.mean():.1%} of the pixels, |gt| mean {np.hypot(*gt[valid].T).mean():.2f} px")
PY
  done
done
