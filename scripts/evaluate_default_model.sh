#!/usr/bin/env bash
# The accuracy table of weights/README.md: the default model, optionally the official
# RAFT-small, OpenCV's DIS (medium) and zero flow on the real pairs of the shared data and on generated
# fisheye and low-light test sets, all measured in this one run.
#
#   scripts/evaluate_default_model.sh [OUTDIR] [EXTRA_WEIGHTS ...]
#
# OUTDIR defaults to build/default_model_eval; EXTRA_WEIGHTS (e.g. the converted official
# raft-small.safetensors) are evaluated beside weights/default.safetensors
# (VKFLOW_DEFAULT_WEIGHTS replaces that file: a candidate model).
# Subsets, for a quicker check (the missing cells read "–"):
#   VKFLOW_EVAL_REAL="sintel-clean middlebury"   real groups (default: all five)
#   VKFLOW_EVAL_GENERATED=""                     generated groups (default: "fisheye lowlight")
#   VKFLOW_EVAL_BASELINES=0                      skip DIS and zero flow (they do not change)
# Each step's wall time goes to stderr and OUTDIR/timing.txt.
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
shared="${VKFLOW_SHARED:-$repo/../shared}"
data="$shared/data"
out="${1:-$repo/build/default_model_eval}"
shift || true
weights=("${VKFLOW_DEFAULT_WEIGHTS:-$repo/weights/default.safetensors}" "$@")
vkflow="${VKFLOW_BIN:-$repo/build/cli/vkflow}"
py=/usr/bin/python3
read -r -a real <<<"${VKFLOW_EVAL_REAL-sintel-clean sintel-final middlebury chairs kitti15}"
read -r -a generated <<<"${VKFLOW_EVAL_GENERATED-fisheye lowlight}"
baselines="${VKFLOW_EVAL_BASELINES:-1}"
mkdir -p "$out"
cd "$repo"
: >"$out/timing.txt"
began=$SECONDS
lap() { # label: the wall seconds since the previous lap
  echo "$1: $((SECONDS - began)) s" | tee -a "$out/timing.txt" >&2
  began=$SECONDS
}

root_of() {
  case "$1" in
    sintel-*) echo "$data/sintel" ;;
    *) echo "$data/$1" ;;
  esac
}

# Generated test sets: seeds disjoint from the training runs' (scene_seed 1000, 2000, 2001).
for variant in "${generated[@]}"; do
  seed=$([ "$variant" = fisheye ] && echo 90210 || echo 90211)
  [ -f "$out/$variant/00007_flow.flo" ] ||
    "$py" -m training.synthetic --out "$out/$variant" --variant "$variant" --count 8 --seed "$seed" --size 384x512
done

tables=()
roots=()
for set in "${real[@]}"; do roots+=("$(root_of "$set")"); done
if [ ${#real[@]} -gt 0 ]; then
  "$vkflow" eval --weights "${weights[@]}" --dataset "${real[@]}" --root "${roots[@]}" --json "$out/real.json"
  tables+=("$out/real.json")
  lap "vkflow eval, real (${real[*]})"
fi
for variant in "${generated[@]}"; do
  "$vkflow" eval --weights "${weights[@]}" --dataset chairs --root "$out/$variant" --json "$out/$variant.json"
  lap "vkflow eval, generated $variant"
done

if [ "$baselines" = 1 ]; then
  dis_args=()
  for i in "${!real[@]}"; do dis_args+=(--dataset "${real[$i]}" "${roots[$i]}"); done
  for baseline in dis zero; do
    flag=$([ $baseline = zero ] && echo --zero || true)
    if [ ${#real[@]} -gt 0 ]; then
      "$py" tests/accuracy/dis_eval.py "${dis_args[@]}" $flag --json "$out/${baseline}_real.json"
      tables+=("$out/${baseline}_real.json")
    fi
    for variant in "${generated[@]}"; do
      "$py" tests/accuracy/dis_eval.py --dataset chairs "$out/$variant" $flag --json "$out/${baseline}_$variant.json"
    done
  done
  lap "DIS and zero flow"
fi

label() { [ "$1" = fisheye ] && echo "fisheye (generated)" || echo "low-light (generated)"; }
for variant in "${generated[@]}"; do
  tables+=("$(label "$variant")=$out/$variant.json")
  if [ "$baselines" = 1 ]; then
    tables+=("$(label "$variant")=$out/dis_$variant.json" "$(label "$variant")=$out/zero_$variant.json")
  fi
done
"$py" tests/accuracy/accuracy_table.py "${tables[@]}" | tee "$out/table.md"
