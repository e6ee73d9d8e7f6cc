#!/usr/bin/env bash
# Installs what vkflow needs, builds it, and estimates the flow of the example pair shipped in
# assets/example_pair (made by scripts/make_example_pair.py, with exact ground truth).
#   bash scripts/run_example.sh [WEIGHTS]
# WEIGHTS: a vkflow .safetensors file, or an official RAFT checkpoint (.pth), converted here.
# Without it, $VKFLOW_WEIGHTS or the project's default weights are used (weights/README.md).
# Outputs go to out/: example.flo, example_viz.png (colour coding), example_figure.png.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
build=${BUILD_DIR:-build-example}  # separate from the test build: tests are off here
cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release -DVKFLOW_BUILD_TESTS=OFF \
  -DVKFLOW_BUILD_BENCHMARKS=OFF
cmake --build "$build" -j"$(nproc)" --target vkflow_cli
mkdir -p out
weights_args=()
if [ $# -ge 1 ]; then
  weights=$1
  case "$weights" in
    *.pth | *.pt)
      converted=out/$(basename "${weights%.*}").safetensors
      /usr/bin/python3 -m weights.convert "$weights" -o "$converted"
      weights=$converted
      ;;
  esac
  weights_args=(--weights "$weights")
fi
pair=assets/example_pair
"$build"/cli/vkflow flow "$pair/frame_1.png" "$pair/frame_2.png" "${weights_args[@]}" \
  -o out/example.flo --viz out/example_viz.png --figure out/example_figure.png --timing
echo "wrote out/example.flo, out/example_viz.png, out/example_figure.png" \
  "(ground truth: $pair/flow.flo)"
