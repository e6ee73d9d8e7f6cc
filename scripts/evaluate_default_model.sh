#!/usr/bin/env bash
# The accuracy table of weights/README.md: the default model, optionally the official
# RAFT-small, OpenCV's DIS (medium) and zero flow on the real pairs of the shared data and on generated
# fisheye and low-light test sets, all measured in this one run.
#
#   scripts/evaluate_default_model.sh [OUTDIR] [EXTRA_WEIGHTS ...]
#
# OUTDIR defaults to build/default_model_eval; EXTRA_WEIGHTS (e.g. the converted official
# raft-small.safetensors) are evaluated beside weights/default.safetensors.
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
shared="${VKFLOW_SHARED:-$repo/../shared}"
data="$shared/data"
out="${1:-$repo/build/default_model_eval}"
shift || true
weights=("${VKFLOW_DEFAULT_WEIGHTS:-$repo/weights/default.safetensors}" "$@")
vkflow="${VKFLOW_BIN:-$repo/build/cli/vkflow}"
py=/usr/bin/python3
mkdir -p "$out"
cd "$repo"

# Generated test sets: seeds disjoint from the training run's (scene_seed 1000).
for variant in fisheye lowlight; do
  seed=$([ "$variant" = fisheye ] && echo 90210 || echo 90211)
  [ -f "$out/$variant/00007_flow.flo" ] ||
    "$py" -m training.synthetic --out "$out/$variant" --variant "$variant" --count 8 --seed "$seed" --size 384x512
done

real=(sintel-clean sintel-final middlebury chairs kitti15)
roots=("$data/sintel" "$data/sintel" "$data/middlebury" "$data/chairs" "$data/kitti15")
"$vkflow" eval --weights "${weights[@]}" --dataset "${real[@]}" --root "${roots[@]}" --json "$out/real.json"
for variant in fisheye lowlight; do
  "$vkflow" eval --weights "${weights[@]}" --dataset chairs --root "$out/$variant" --json "$out/$variant.json"
done

dis_args=()
for i in "${!real[@]}"; do dis_args+=(--dataset "${real[$i]}" "${roots[$i]}"); done
for baseline in dis zero; do
  flag=$([ $baseline = zero ] && echo --zero || true)
  "$py" tests/accuracy/dis_eval.py "${dis_args[@]}" $flag --json "$out/${baseline}_real.json"
  for variant in fisheye lowlight; do
    "$py" tests/accuracy/dis_eval.py --dataset chairs "$out/$variant" $flag --json "$out/${baseline}_$variant.json"
  done
done

"$py" tests/accuracy/accuracy_table.py "$out/real.json" "$out/dis_real.json" "$out/zero_real.json" \
  "fisheye (generated)=$out/fisheye.json" "fisheye (generated)=$out/dis_fisheye.json" \
  "fisheye (generated)=$out/zero_fisheye.json" \
  "low-light (generated)=$out/lowlight.json" "low-light (generated)=$out/dis_lowlight.json" \
  "low-light (generated)=$out/zero_lowlight.json" |
  tee "$out/table.md"
