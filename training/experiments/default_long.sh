#!/usr/bin/env bash
# The default model's long CPU run: stage 1 (configs/default_model_stage1.json, pinhole scenes)
# then stage 2 (configs/default_model_stage2.json: plus fisheye scenes through the WoodScape
# lenses and the low-light pass), stage 2 starting from stage 1's final.pt. Re-running the
# same command resumes: a stage with final.pt is done, one with checkpoint.pt goes on.
#
#   nohup nice -n 19 bash training/experiments/default_long.sh RUN_DIR INIT STOP_AT_UTC \
#       [STAGE1_CPU_S [STAGE2_CPU_S]] > RUN_DIR.log 2>&1 &
#
# INIT: a safetensors file (e.g. weights/default.safetensors) or a training .pt (a study
# snapshot). Each stage's one-cycle schedule is sized to end with its CPU budget (process CPU
# seconds on one thread, at the measured CPU seconds per step); both stop at STOP_AT_UTC
# (e.g. 2026-12-16T20:05:00) at the latest, as finished runs (final.pt), so stage 2 may then
# be short or empty.
set -euo pipefail
repo="$(cd "$(dirname "$0")/../.." && pwd)"
run="$(mkdir -p "$1" && cd "$1" && pwd)"
init="$(cd "$(dirname "$2")" && pwd)/$(basename "$2")"
stop="$3"
stage1_cpu="${4:-1200}"
stage2_cpu="${5:-2400}"
# CPU seconds per step on one thread (training/README.md, the study's profile).
stage1_step_s="${VKFLOW_STAGE1_STEP_S:-4.2}"
stage2_step_s="${VKFLOW_STAGE2_STEP_S:-3.6}"
py=/usr/bin/python3
export OMP_NUM_THREADS=1
cd "$repo"

init_json() {
  case "$1" in
    *.safetensors) echo "{\"safetensors\": \"$1\"}" ;;
    *) echo "{\"checkpoint\": \"$1\"}" ;;
  esac
}

stage() { # name config init cpu_s step_s
  local out="$run/$1"
  if [ -f "$out/final.pt" ]; then
    echo "$1: done ($out/final.pt)"
    return
  fi
  local steps resume=()
  steps=$("$py" -c "print(max(10, int($4 / $5)))")
  [ -f "$out/checkpoint.pt" ] && resume=(--resume)
  echo "$1: $steps steps for $4 CPU s, stop at $stop UTC at the latest, $(date -u +%FT%TZ)"
  "$py" -m training.train --config "$2" "${resume[@]}" \
    --set "output=$out" --set "model.init=$(init_json "$3")" --set "optim.steps=$steps" \
    --set "cpu_budget_s=$4" --set "stop_at_utc=$stop"
}

stage stage1 default_model_stage1 "$init" "$stage1_cpu" "$stage1_step_s"
stage stage2 default_model_stage2 "$run/stage1/final.pt" "$stage2_cpu" "$stage2_step_s"
"$py" -m training.export "$run/stage2/final.pt" -o "$run/default_long_f16.safetensors" --fp16
echo "exported $run/default_long_f16.safetensors, $(date -u +%FT%TZ)"
