#!/usr/bin/env bash
# The default model's GPU run: one NVIDIA GPU, a recent PyTorch, no network.
#
#   OUT=/some/dir bash training/gpu/train_default.sh
#
# Trains configs/default_model_gpu.json (AMP, batch 12, the stage-2 mixture with fisheye
# lenses and the low-light pass) from weights/default.safetensors, checkpoints every minute
# under $VKFLOW_GPU_WORK (default /tmp/vkflow_gpu_run; re-running resumes there), stops on
# its own after VKFLOW_GPU_TRAIN_S wall seconds (default 450) and is killed at 500 s at the
# latest, then writes $OUT/default_gpu_f16.safetensors, log.csv, config.json, summary.json
# (small files; the checkpoints stay out of $OUT). All of it ends within 9 minutes.
# VKFLOW_GPU_SMOKE=1 runs the same path on the CPU for two tiny steps (the test suite).
set -euo pipefail
repo="$(cd "$(dirname "$0")/../.." && pwd)"
out="${OUT:?set OUT to the directory for the weights and the log}"
work="${VKFLOW_GPU_WORK:-/tmp/vkflow_gpu_run}"
train_s="${VKFLOW_GPU_TRAIN_S:-450}"
py="${PYTHON:-python3}"
smoke=()
[ "${VKFLOW_GPU_SMOKE:-0}" = 1 ] && smoke=(--smoke)
cd "$repo"
mkdir -p "$out" "$work"
started=$(date +%s)
# The trainer stops itself at train_s; timeout is the hard stop should it hang.
status=0
timeout -k 10 500 "$py" -m training.gpu.run train --work "$work" --seconds "$train_s" \
  "${smoke[@]}" 2>&1 | tee "$out/train_output.txt" || status=$?
"$py" -m training.gpu.run export --work "$work" --out "$out"
echo "gpu run: training exit status $status, $(($(date +%s) - started)) s in all" |
  tee -a "$out/train_output.txt"
