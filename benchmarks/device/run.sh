#!/usr/bin/env bash
# The device check, for a machine with a real GPU and no network: one command that runs
# vkflow's operator and golden tests through the machine's Vulkan driver, times RAFT-small and
# RAFT-large with vkflow_raft_bench, times torchvision's RAFT on the same machine and the same
# pair (CUDA fp32 and fp16 when torch sees a GPU, else the CPU), and writes one JSON
# (OUT/device_check.json) and a log (OUT/device_check.log). It keeps to a time budget: every
# step is given only what is left, and a step cut short is recorded as such.
#
#   benchmarks/device/run.sh [--build DIR] [--out DIR] [--budget SECONDS] [--quick]
#
# --build: a built tree (default build; configured and built here when it has no vkflow).
# --budget: the whole run, default 420 s (the check must end within 8 minutes).
# --quick: 128x128, 2 iterations and a few tests: how the test suite checks this script on
#          lavapipe. Exit status: 0 when every test passed and both models ran, 1 otherwise.
set -uo pipefail

repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
python=/usr/bin/python3
build="$repo/build" out="" budget=420 quick=0
while [[ $# -gt 0 ]]; do
  case "$1" in
    --build) build=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    --budget) budget=$2; shift 2 ;;
    --quick) quick=1; shift ;;
    -h|--help) sed -n '2,15p' "$0"; exit 0 ;;
    *) echo "run.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
build=$(mkdir -p "$build" && cd "$build" && pwd)
out=${out:-"$build/device_check"}
mkdir -p "$out"
log="$out/device_check.log"
: > "$log"
start=$(date +%s)
left() { echo $((budget - ($(date +%s) - start))); }
say() { echo "== $* ($(($(date +%s) - start)) s)" | tee -a "$log"; }
# Runs a step under what is left of the budget; its output goes to the log and to FILE.
step() { # FILE COMMAND...
  local file=$1 remaining rc
  shift
  remaining=$(left)
  if ((remaining < 5)); then
    echo "out of time" > "$file"
    return 124
  fi
  timeout "$remaining" "$@" > "$file" 2>> "$log"
  rc=$?
  cat "$file" >> "$log"
  return $rc
}
declare -A status

if [[ ! -x "$build/cli/vkflow" ]]; then
  say "building in $build"
  step "$out/build.txt" bash -c "cmake -S '$repo' -B '$build' -G Ninja -DCMAKE_BUILD_TYPE=Release \
    && cmake --build '$build' -j$(nproc)"
  status[build]=$?
fi

say "devices"
step "$out/devices.json" "$build/cli/vkflow" devices --json
status[devices]=$?
command -v nvidia-smi > /dev/null && nvidia-smi -L > "$out/nvidia_smi.txt" 2>&1

if ((quick)); then
  size=(--height 128 --width 128) iters=2 repeats=1
  ops_filter='OpsTest.Winograd*:OpsTest.Conv*'
  golden_filter='Torchvision/GoldenTest.MatchesTorchvision/raft_small_128x160_*'
else
  size=(--height 440 --width 1024) iters=12 repeats=3
  ops_filter='*'
  golden_filter='Torchvision/GoldenTest.*'
fi

if [[ ! -f "$build/golden/raft_small_weights.safetensors" ]]; then
  say "golden fixtures (torchvision)"
  step "$out/golden_fixtures.txt" "$python" "$repo/tests/golden/make_golden.py" "$build/golden"
  status[golden_fixtures]=$?
fi
say "operator tests"
step "$out/ops.txt" env VKFLOW_VALIDATION="${VKFLOW_VALIDATION:-0}" \
  "$build/tests/vkflow_ops_tests" --gtest_filter="$ops_filter" --gtest_output="json:$out/ops.json"
status[ops]=$?
say "golden tests (against torchvision)"
step "$out/golden.txt" env VKFLOW_VALIDATION="${VKFLOW_VALIDATION:-0}" \
  "$build/tests/vkflow_raft_tests" --gtest_filter="$golden_filter" \
  --gtest_output="json:$out/golden.json"
status[golden]=$?

# The golden fixtures' seeded random weights: timing does not depend on the values.
weights="$build/golden"
cuda=$("$python" -c "import torch; print(int(torch.cuda.is_available()))" 2> /dev/null || echo 0)
for model in small large; do
  say "vkflow RAFT-$model"
  step "$out/vkflow_$model.txt" "$build/benchmarks/vkflow_raft_bench" \
    --weights "$weights/raft_${model}_weights.safetensors" "${size[@]}" --iters "$iters" \
    --repeats "$repeats" --save-pair "$out/pair"
  status[vkflow_$model]=$?
  say "vkflow RAFT-$model fp16"
  step "$out/vkflow_${model}_fp16.txt" "$build/benchmarks/vkflow_raft_bench" \
    --weights "$weights/raft_${model}_weights.safetensors" "${size[@]}" --iters "$iters" \
    --repeats "$repeats" --precision fp16
  status[vkflow_${model}_fp16]=$?
  if [[ $cuda == 1 ]]; then
    runs=("cuda fp32:--device cuda" "cuda fp16:--device cuda --fp16")
  else
    runs=("cpu fp32:--threads $(nproc)")
  fi
  for run in "${runs[@]}"; do
    name=${run%%:*} name=${name// /_}
    say "torchvision RAFT-$model ${run%%:*}"
    # shellcheck disable=SC2086  # the options are words on purpose
    step "$out/torchvision_${model}_$name.txt" "$python" "$repo/benchmarks/torchvision_bench.py" \
      "$weights/raft_${model}_weights.safetensors" "$out/pair" --iters "$iters" --repeats "$repeats" \
      ${run#*:}
    status[torchvision_${model}_$name]=$?
  done
done

statuses=""
for key in "${!status[@]}"; do statuses+="$key=${status[$key]} "; done
say "summary"
"$python" - "$out" "$budget" "$(($(date +%s) - start))" "$quick" "$statuses" << 'PY' | tee -a "$log"
import glob, json, os, platform, sys

out, budget, elapsed, quick, statuses = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4] == "1", sys.argv[5]
steps = dict(s.split("=") for s in statuses.split())

def last_json(path):
    try:
        return json.loads(open(path).read().strip().splitlines()[-1])
    except (OSError, ValueError, IndexError):
        return None

def whole_json(path):
    try:
        return json.load(open(path))
    except (OSError, ValueError):
        return None

def gtest(path):
    try:
        r = json.load(open(path))
    except (OSError, ValueError):
        return None
    return {"tests": r["tests"], "failures": r["failures"], "disabled": r.get("disabled", 0)}

cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "?")
flags = next((l.split(":", 1)[1].split() for l in open("/proc/cpuinfo") if l.startswith("flags")), [])
report = {
    "quick": quick,
    "budget_s": budget,
    "elapsed_s": elapsed,
    "machine": {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "vector": [f for f in ("avx2", "avx512f", "fma") if f in flags],
        "kernel": platform.release(),
        "nvidia_smi": open(os.path.join(out, "nvidia_smi.txt")).read().strip()
        if os.path.exists(os.path.join(out, "nvidia_smi.txt")) else None,
    },
    "devices": (whole_json(os.path.join(out, "devices.json")) or {}).get("devices"),
    "tests": {"ops": gtest(os.path.join(out, "ops.json")), "golden": gtest(os.path.join(out, "golden.json"))},
    "steps_exit_status": {k: int(v) for k, v in sorted(steps.items())},
    "vkflow": {},
    "torchvision": {},
    "ratios_torchvision_over_vkflow": {},
}
for model in ("small", "large"):
    v = last_json(os.path.join(out, f"vkflow_{model}.txt"))
    v16 = last_json(os.path.join(out, f"vkflow_{model}_fp16.txt"))
    report["vkflow"][model] = v
    report["vkflow"][f"{model}_fp16"] = v16
    for path in sorted(glob.glob(os.path.join(out, f"torchvision_{model}_*.txt"))):
        name = os.path.basename(path)[len(f"torchvision_{model}_"):-4]
        t = last_json(path)
        report["torchvision"][f"{model}_{name}"] = t
        for key, run in ((model, v), (f"{model}_fp16", v16)):
            if run and t:
                report["ratios_torchvision_over_vkflow"][f"{key}_vs_{name}"] = t["wall_ms"] / run["gpu_ms"]
json.dump(report, open(os.path.join(out, "device_check.json"), "w"), indent=2)

ok = all(report["tests"][k] and report["tests"][k]["tests"] > 0 and report["tests"][k]["failures"] == 0
         for k in ("ops", "golden")) and all(report["vkflow"].values()) and all(v == 0 for v in report["steps_exit_status"].values())
ok = ok and bool(report["devices"])
for model, v in report["vkflow"].items():
    if v:
        print(f"vkflow RAFT-{model}: {v['gpu_ms']:.1f} ms GPU per frame, {v['iteration_mean_ms']:.1f} ms per iteration, {v['corr']} correlation")
for name, t in report["torchvision"].items():
    if t:
        print(f"torchvision RAFT-{name}: {t['wall_ms']:.1f} ms per frame")
for name, r in report["ratios_torchvision_over_vkflow"].items():
    print(f"ratio torchvision/vkflow {name}: {r:.2f}")
print(f"tests: ops {report['tests']['ops']}, golden {report['tests']['golden']}")
print(f"{'PASS' if ok else 'FAIL'}: wrote {os.path.join(out, 'device_check.json')} in {elapsed} s of {budget}")
sys.exit(0 if ok else 1)
PY
