// `vkflow bench`: per-stage and per-iteration GPU latency of one model on this device, the
// first thing to run when porting to a new board.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>

#include "cli/cli_args.hpp"
#include "cli/cli_commands.hpp"
#include "cli/cli_common.hpp"
#include "cli/cli_json.hpp"

namespace vkflow::cli {

namespace {

const OptionSpec kBenchOptions[] = {
    {"--size", OptionKind::kValue, ""},      {"--weights", OptionKind::kValue, ""},
    {"--model", OptionKind::kValue, ""},     {"--iters", OptionKind::kValue, ""},
    {"--corr", OptionKind::kValue, ""},      {"--device", OptionKind::kValue, ""},
    {"--warmup", OptionKind::kValue, ""},    {"--repeats", OptionKind::kValue, ""},
    {"--json", OptionKind::kFlag, ""},       {"--memory-budget", OptionKind::kValue, ""},
    {"--precision", OptionKind::kValue, ""},
};

constexpr int kDefaultWidth = 1024, kDefaultHeight = 440;  // a KITTI-like driving frame

// A textured frame and the same texture moved by a few pixels: the cost of the network does
// not depend on the content, but a flat image would hide nothing and prove nothing either.
std::vector<uint8_t> textured_frame(int width, int height, float shift_x, float shift_y) {
  std::vector<uint8_t> rgb(size_t(width) * height * 3);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      const float u = float(x) - shift_x, v = float(y) - shift_y;
      const float value[3] = {
          127.5f + 60 * std::sin(u * 0.11f) + 60 * std::cos(v * 0.07f),
          127.5f + 90 * std::sin((u + v) * 0.05f) * std::cos(u * 0.013f),
          127.5f + 120 * std::sin(u * 0.031f + v * 0.023f),
      };
      for (int c = 0; c < 3; ++c)
        rgb[(size_t(y) * width + x) * 3 + c] =
            static_cast<uint8_t>(std::clamp(value[c], 0.f, 255.f));
    }
  return rgb;
}

struct Summary {
  double median = 0, p90 = 0, max = 0;
  size_t samples = 0;
};

// Nearest-rank percentiles: with few repeats an interpolated p90 would be a made-up value.
Summary summarize(std::vector<double> values) {
  Summary s;
  if (values.empty()) return s;
  std::sort(values.begin(), values.end());
  const auto rank = [&](double q) {
    const size_t index = static_cast<size_t>(std::ceil(q * double(values.size())));
    return values[std::clamp<size_t>(index, 1, values.size()) - 1];
  };
  s.median = rank(0.5);
  s.p90 = rank(0.9);
  s.max = values.back();
  s.samples = values.size();
  return s;
}

nlohmann::json to_json(const Summary& s) {
  return {{"median_ms", s.median}, {"p90_ms", s.p90}, {"max_ms", s.max}, {"samples", s.samples}};
}

bool is_iteration(const std::string& label) {
  return label.rfind("iteration ", 0) == 0;
}

}  // namespace

int run_bench(std::span<const std::string> arg_list) {
  const ParsedArgs args = parse_args(arg_list, kBenchOptions);
  expect_positionals(args, {});
  int width = kDefaultWidth, height = kDefaultHeight;
  if (const auto size = args.value("--size")) std::tie(width, height) = parse_size("--size", *size);
  if (Status size = check_image_size(width, height); !size.ok())
    usage_error("--size " + std::to_string(width) + "x" + std::to_string(height) + ": " +
                size.error().message);
  EstimateOptions estimate;
  estimate.iterations = args.integer("--iters", 1, 1000).value_or(estimate.iterations);
  if (const auto mode = args.choice("--corr", kCorrelationModes))
    estimate.correlation = *parse_correlation(*mode);
  const int warmup = args.integer("--warmup", 0, 1000).value_or(1);
  const int repeats = args.integer("--repeats", 1, 100000).value_or(5);
  EngineRequest request;
  if (const auto precision = args.choice("--precision", kPrecisions))
    request.precision = *parse_precision(*precision);
  if (const auto model = args.choice("--model", kModels))
    request.architecture = parse_architecture(*model);
  request.device = args.value("--device").value_or("");
  if (const auto mib = args.integer("--memory-budget", 1, 1 << 20))
    request.memory_budget_bytes = uint64_t(*mib) << 20;
  request.weights = resolve_weights(args.value("--weights"));
  const auto engine = open_engine(request);
  auto session = unwrap_with(engine->create_session(), "cannot create a session");

  const std::vector<uint8_t> frame1 = textured_frame(width, height, 0, 0);
  const std::vector<uint8_t> frame2 = textured_frame(width, height, 3.5f, -2.25f);
  const ImageView view1{frame1.data(), width, height, 0, PixelFormat::kRgb8};
  const ImageView view2{frame2.data(), width, height, 0, PixelFormat::kRgb8};
  std::vector<float> flow(size_t(width) * height * 2);
  const FlowView out{flow.data(), width, height, 0};
  const auto run = [&] {
    unwrap_with(session->estimate_into(view1, view2, estimate, out), "flow estimation failed");
  };

  // Warm-up frames pay for pipeline compilation, recording and allocation.
  for (int i = 0; i < warmup; ++i) run();
  // Per label, one sample per frame; "iteration" pools every iteration of every frame.
  std::map<std::string, std::vector<double>> stage_ms;
  std::vector<std::string> stage_order;
  std::vector<double> gpu_total_ms, wall_ms;
  for (int r = 0; r < repeats; ++r) {
    const auto start = std::chrono::steady_clock::now();
    run();
    wall_ms.push_back(
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
            .count());
    double total = 0;
    for (const auto& stage : session->last_timings()) {
      total += stage.milliseconds;
      // Every iteration is one sample of the same quantity: pooled, not listed one by one.
      const std::string label = is_iteration(stage.label) ? "iteration" : stage.label;
      auto [it, added] = stage_ms.try_emplace(label);
      if (added) stage_order.push_back(label);
      it->second.push_back(stage.milliseconds);
    }
    gpu_total_ms.push_back(total);
  }

  const DeviceDescription& device = engine->device();
  const CorrelationMode used = engine->resolve_correlation(width, height);
  // Taken while the session is alive: what a stream at this size costs, model included.
  const DeviceMemoryStats memory = engine->memory_stats();
  if (args.has("--json")) {
    nlohmann::json stages = nlohmann::json::object();
    for (const auto& label : stage_order) stages[label] = to_json(summarize(stage_ms[label]));
    const nlohmann::json report = {
        {"device", device_json(device)},
        {"model", to_string(engine->architecture())},
        {"precision", to_string(engine->precision())},
        {"width", width},
        {"height", height},
        {"iterations", estimate.iterations},
        {"correlation",
         to_string(estimate.correlation == CorrelationMode::kAuto ? used : estimate.correlation)},
        {"warmup", warmup},
        {"repeats", repeats},
        {"stages", stages},
        {"device_memory",
         {{"reserved_bytes", memory.reserved_bytes},
          {"live_bytes", memory.live_bytes},
          {"peak_live_bytes", memory.peak_live_bytes},
          {"allocations", memory.allocations}}},
        {"gpu_total", to_json(summarize(gpu_total_ms))},
        {"wall", to_json(summarize(wall_ms))},
    };
    std::cout << report.dump(2) << "\n";
    return kExitOk;
  }

  std::printf(
      "%s%s, RAFT-%s %s, %dx%d, %d iterations, %s correlation\n", device.name.c_str(),
      device.is_cpu ? " (CPU)" : "", to_string(engine->architecture()),
      to_string(engine->precision()), width, height, estimate.iterations,
      to_string(estimate.correlation == CorrelationMode::kAuto ? used : estimate.correlation));
  std::printf("storage buffers up to %llu MiB, %llu MiB device memory; %d warm-up, %d timed\n",
              static_cast<unsigned long long>(device.max_storage_buffer_bytes >> 20),
              static_cast<unsigned long long>(device.device_memory_bytes >> 20), warmup, repeats);
  const auto mib = [](uint64_t bytes) { return double(bytes) / double(1 << 20); };
  std::printf(
      "device memory: %.1f MiB reserved, %.1f MiB live, %.1f MiB peak live (%llu "
      "allocations)\n",
      mib(memory.reserved_bytes), mib(memory.live_bytes), mib(memory.peak_live_bytes),
      static_cast<unsigned long long>(memory.allocations));
  std::printf("\n  %-14s %10s %10s %10s %8s\n", "GPU ms", "median", "p90", "max", "samples");
  const auto row = [](const std::string& label, const Summary& s) {
    std::printf("  %-14s %10.3f %10.3f %10.3f %8zu\n", label.c_str(), s.median, s.p90, s.max,
                s.samples);
  };
  for (const auto& label : stage_order) row(label, summarize(stage_ms[label]));
  row("total (GPU)", summarize(gpu_total_ms));
  row("frame (wall)", summarize(wall_ms));
  return kExitOk;
}

}  // namespace vkflow::cli
