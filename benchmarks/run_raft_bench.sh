#!/usr/bin/env bash
# RAFT-large and RAFT-small on vkflow and on torchvision (CPU), same weights, same input,
# same iterations, in one run; prints a table. See benchmarks/README.md.
#
#   benchmarks/run_raft_bench.sh [--large W.safetensors] [--small W.safetensors]
#       [--build DIR] [--out DIR] [--sizes 1024x440,1280x966] [--iters 12] [--repeats 2]
#       [--corr auto|volume|onthefly] [--precisions fp32,fp16] [--threads T] [--wait-idle]
#       [--max-load L] [--busy-ok]
#
# --sizes: width x height of each run (default 1024x440 and 1280x966; --height H --width W
# sets one). --precisions: vkflow runs each model once per precision (default fp32,fp16);
# torchvision runs in fp32, and every row's ratio is against it. Each vkflow run starts with
# empty shader and pipeline caches (a folder of its own under --out): its first frame is the
# cold one; a second process then times the warm first frame and the steady frames.
# Without --large/--small, seeded random weights are generated (timing does not depend on
# the values). --threads sets torchvision's threads (default: torch's default, all cores).
# --wait-idle waits, before timing, until no vkflow test binary runs (up to 30 min) and then
# until the 1-minute load average is below --max-load (default 1; up to 10 min, then it goes
# on with a warning). The load averages before and after are printed with the results.
# Before timing, the CPU time other processes use is sampled for 3 s: above a quarter of one
# core the run refuses (exit 3), since the numbers would be the neighbours' as much as ours,
# unless --busy-ok is given.
set -euo pipefail

repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
python=/usr/bin/python3
build="$repo/build"
out=""
large="" small=""
sizes=1024x440,1280x966 height="" width=""
iters=12 repeats=2 corr=auto threads=0 wait_idle=0 max_load=1 busy_ok=0
precisions=fp32,fp16

while [[ $# -gt 0 ]]; do
  case "$1" in
    --large) large=$2; shift 2 ;;
    --small) small=$2; shift 2 ;;
    --build) build=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    --sizes) sizes=$2; shift 2 ;;
    --height) height=$2; shift 2 ;;
    --width) width=$2; shift 2 ;;
    --iters) iters=$2; shift 2 ;;
    --repeats) repeats=$2; shift 2 ;;
    --corr) corr=$2; shift 2 ;;
    --precisions) precisions=$2; shift 2 ;;
    --threads) threads=$2; shift 2 ;;
    --wait-idle) wait_idle=1; shift ;;
    --busy-ok) busy_ok=1; shift ;;
    --max-load) max_load=$2; shift 2 ;;
    -h|--help) sed -n '2,23p' "$0"; exit 0 ;;
    *) echo "run_raft_bench.sh: unknown option $1" >&2; exit 2 ;;
  esac
done

if [[ -n "$height" || -n "$width" ]]; then sizes="${width:-1024}x${height:-440}"; fi
for size in ${sizes//,/ }; do
  [[ "$size" =~ ^[0-9]+x[0-9]+$ ]] || { echo "run_raft_bench.sh: --sizes takes WxH[,WxH...], not '$size'" >&2; exit 2; }
done
bench="$build/benchmarks/vkflow_raft_bench"
if [[ ! -x "$bench" ]]; then
  echo "run_raft_bench.sh: $bench not found; build it: cmake --build $build --target vkflow_raft_bench" >&2
  exit 1
fi
out=${out:-"$build/raft_bench"}
mkdir -p "$out"

if [[ -z "$large" || -z "$small" ]]; then
  if [[ ! -f "$out/weights/raft_large.safetensors" || ! -f "$out/weights/raft_small.safetensors" ]]; then
    echo "== generating seeded random weights in $out/weights"
    "$python" "$repo/benchmarks/make_bench_weights.py" "$out/weights"
  fi
  large=${large:-"$out/weights/raft_large.safetensors"}
  small=${small:-"$out/weights/raft_small.safetensors"}
fi

if [[ $wait_idle -eq 1 ]]; then
  echo "== waiting for the vkflow test binaries to finish and the load to drop below $max_load"
  for _ in $(seq 90); do
    pgrep -f 'vkflow_[a-z_]*tests' >/dev/null || break
    sleep 20
  done
  for _ in $(seq 60); do
    awk -v l="$(cut -d' ' -f1 /proc/loadavg)" -v m="$max_load" 'BEGIN { exit !(l < m) }' && break
    sleep 10
  done
  awk -v l="$(cut -d' ' -f1 /proc/loadavg)" -v m="$max_load" 'BEGIN { exit !(l < m) }' ||
    echo "run_raft_bench.sh: warning: load still at or above $max_load; timing anyway" >&2
fi
# Busy share of the machine's CPUs over 3 s (from /proc/stat: everything but idle and iowait).
busy_cores() {
  local a b
  a=$(head -1 /proc/stat)
  sleep 3
  b=$(head -1 /proc/stat)
  awk -v a="$a" -v b="$b" -v n="$(nproc)" 'BEGIN {
    split(a, x); split(b, y); total = 0; idle = 0
    for (i = 2; i <= 11; ++i) total += y[i] - x[i]
    idle = (y[5] - x[5]) + (y[6] - x[6])
    printf "%.2f", (total > 0 ? n * (total - idle) / total : 0) }'
}
busy=$(busy_cores)
echo "== other work on the CPUs before timing: $busy cores busy (sampled for 3 s)"
if awk -v b="$busy" 'BEGIN { exit !(b > 0.25) }' && [[ $busy_ok -eq 0 ]]; then
  echo "run_raft_bench.sh: the machine is busy ($busy cores in use by other processes);" \
    "stop them, use --wait-idle, or time anyway with --busy-ok" >&2
  exit 3
fi
echo "== load before: $(cut -d' ' -f1-3 /proc/loadavg)"

threads_arg=()
[[ "$threads" != 0 ]] && threads_arg=(--threads "$threads")
for size in ${sizes//,/ }; do
  width=${size%x*} height=${size#*x}
  dir="$out/$size"
  mkdir -p "$dir"
  for model in large small; do
    weights=$large
    [[ $model == small ]] && weights=$small
    for precision in ${precisions//,/ }; do
      run=(--weights "$weights" --height "$height" --width "$width" --iters "$iters" --corr "$corr"
           --precision "$precision")
      cache="$dir/cache_${model}_$precision"
      rm -rf "$cache" && mkdir -p "$cache"
      echo "== vkflow RAFT-$model $precision $size: cold first frame (empty caches)"
      MESA_SHADER_CACHE_DIR="$cache" VKFLOW_PIPELINE_CACHE_DIR="$cache" "$bench" "${run[@]}" \
        --repeats 1 | tee "$dir/vkflow_${model}_${precision}_cold.log"
      echo "== vkflow RAFT-$model $precision $size"
      MESA_SHADER_CACHE_DIR="$cache" VKFLOW_PIPELINE_CACHE_DIR="$cache" "$bench" "${run[@]}" \
        --repeats "$repeats" --save-pair "$dir/pair" | tee "$dir/vkflow_${model}_$precision.log"
    done
    echo "== torchvision RAFT-$model $size"
    "$python" "$repo/benchmarks/torchvision_bench.py" "$weights" "$dir/pair" --iters "$iters" \
      --repeats "$repeats" "${threads_arg[@]}" | tee "$dir/torchvision_$model.log"
  done
done
echo "== load after: $(cut -d' ' -f1-3 /proc/loadavg)"

"$python" - "$out" "$precisions" "$sizes" <<'PY'
import json, os, sys
out, precisions, sizes = sys.argv[1], sys.argv[2].split(","), sys.argv[3].split(",")
last = lambda path: json.loads(open(path).read().strip().splitlines()[-1])
head = ("model", "precision", "corr", "vkflow GPU ms", "vkflow wall ms", "ms/iteration", "torchvision ms",
        "ratio tv/vkflow", "first frame cold / warm s", "device MiB reserved / peak live",
        "mean flow vkflow | torchvision")
for size in sizes:
  d = os.path.join(out, size)
  rows = []
  for model in ("large", "small"):
    t = last(os.path.join(d, f"torchvision_{model}.log"))
    for precision in precisions:
      v = last(os.path.join(d, f"vkflow_{model}_{precision}.log"))
      cold = last(os.path.join(d, f"vkflow_{model}_{precision}_cold.log"))
      rows.append((f"RAFT-{model}", precision, v["corr"], f"{v['gpu_ms']:.0f}", f"{v['wall_ms']:.0f}",
                   f"{v['iteration_mean_ms']:.0f}", f"{t['wall_ms']:.0f} ({t['threads']} thr)",
                   f"{t['wall_ms'] / v['gpu_ms']:.2f}",
                   f"{cold['warmup_wall_ms'] / 1e3:.2f} / {v['warmup_wall_ms'] / 1e3:.2f}",
                   f"{v['reserved_bytes'] / 2**20:.0f} / {v['peak_live_bytes'] / 2**20:.0f}",
                   f"{v['mean_flow'][0]:.3f},{v['mean_flow'][1]:.3f} | "
                   f"{t['mean_flow'][0]:.3f},{t['mean_flow'][1]:.3f}"))
      info = f"{v['width']}x{v['height']}, {v['iterations']} iterations, {v['repeats']} timed runs (medians)"
  widths = [max(len(str(r[i])) for r in rows + [head]) for i in range(len(head))]
  print(f"\n{info}; ratio = torchvision ms / vkflow GPU ms (> 1: vkflow faster); first frame: the "
        "estimate's wall time, pipeline compilation included, with empty and with warm caches")
  for r in [head] + rows:
    print("  ".join(str(c).ljust(w) for c, w in zip(r, widths)))
PY
