// RAFT end-to-end benchmark: one model, one synthetic image pair, per-stage GPU milliseconds
// from the estimator's timestamps, wall time per frame and peak device memory.
//   vkflow_raft_bench --weights W.safetensors [--height 440] [--width 1024] [--iters 12]
//                     [--repeats 2] [--corr auto|volume|onthefly] [--save-pair DIR]
//                     [--profile]
// One warm-up frame (pipeline compilation, recording, allocation), then N timed frames.
// --profile times every dispatch: GPU ms per shader and, per kind of op (convs by kernel and
// algorithm, the correlation volume and lookup), ms, GFLOP and GFLOP/s as a share of the
// device's FMA peak, measured first. The last line of stdout is one JSON object with the same
// numbers.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "bench_timing.hpp"
#include "raft/estimator.hpp"
#include "raft/model.hpp"
#include "raft/weights.hpp"
#include "runtime/context.hpp"
#include "runtime/memory.hpp"
#include "vkflow/io/image_io.hpp"

using namespace vkflow;

namespace {

struct Args {
  std::string weights;
  int height = 440, width = 1024, iterations = 12, repeats = 2;
  CorrelationMode corr = CorrelationMode::kAuto;
  Precision precision = Precision::kFp32;
  std::string save_pair;  // directory for image1.png / image2.png, or empty
  bool profile = false;   // time every dispatch: GPU ms per shader in each stage
};

const char* kUsage =
    "usage: vkflow_raft_bench --weights W.safetensors [--height H] [--width W] [--iters N]\n"
    "                         [--repeats N] [--corr auto|volume|onthefly] [--save-pair DIR]\n"
    "                         [--precision fp32|fp16] [--profile]\n";

Result<Args> parse_args(int argc, char** argv) {
  Args a;
  for (int i = 1; i < argc; ++i) {
    const std::string flag = argv[i];
    if (flag == "--profile") {
      a.profile = true;
      continue;
    }
    if (i + 1 >= argc) return Error{ErrorCode::kInvalidArgument, flag + " needs a value"};
    const std::string value = argv[++i];
    const auto positive = [&](int& field) -> Status {
      field = std::atoi(value.c_str());
      if (field <= 0)
        return Error{ErrorCode::kInvalidArgument, flag + " must be a positive integer"};
      return {};
    };
    Status status;
    if (flag == "--weights") {
      a.weights = value;
    } else if (flag == "--height") {
      status = positive(a.height);
    } else if (flag == "--width") {
      status = positive(a.width);
    } else if (flag == "--iters") {
      status = positive(a.iterations);
    } else if (flag == "--repeats") {
      status = positive(a.repeats);
    } else if (flag == "--save-pair") {
      a.save_pair = value;
    } else if (flag == "--corr") {
      const auto mode = parse_correlation(value);
      if (!mode)
        return Error{ErrorCode::kInvalidArgument, "--corr must be auto, volume or onthefly"};
      a.corr = *mode;
    } else if (flag == "--precision") {
      const auto precision = parse_precision(value);
      if (!precision) return Error{ErrorCode::kInvalidArgument, "--precision must be fp32 or fp16"};
      a.precision = *precision;
    } else {
      return Error{ErrorCode::kInvalidArgument, "unknown option " + flag};
    }
    if (!status.ok()) return status.error();
  }
  if (a.weights.empty()) return Error{ErrorCode::kInvalidArgument, "--weights is required"};
  return a;
}

// Deterministic value noise in [0, 1) for an integer lattice point (no RNG state, so the
// image is the same on every platform and compiler).
double lattice_value(int x, int y, int channel, int octave) {
  uint32_t h = uint32_t(x) * 0x8da6b343u ^ uint32_t(y) * 0xd8163841u ^
               uint32_t(channel) * 0xcb1ab31fu ^ uint32_t(octave) * 0x165667b1u;
  h ^= h >> 15;
  h *= 0x2c1b3c6du;
  h ^= h >> 12;
  h *= 0x297a2d39u;
  h ^= h >> 15;
  return (h >> 8) * (1.0 / 16777216.0);
}

// A smooth texture with detail at several scales (bilinear value-noise octaves). Pure noise
// would leave RAFT no correspondence; timing does not depend on it, but a well-posed pair
// keeps the flow values (and any data-dependent work) realistic.
double texture(double x, double y, int channel) {
  const struct { double cell, weight; } octaves[] = {{48, 0.5}, {12, 0.3}, {3, 0.2}};
  double sum = 0;
  for (int o = 0; o < 3; ++o) {
    const double u = x / octaves[o].cell, v = y / octaves[o].cell;
    const int x0 = int(std::floor(u)), y0 = int(std::floor(v));
    const double fx = u - x0, fy = v - y0;
    const double top =
        (1 - fx) * lattice_value(x0, y0, channel, o) + fx * lattice_value(x0 + 1, y0, channel, o);
    const double bottom = (1 - fx) * lattice_value(x0, y0 + 1, channel, o) +
                          fx * lattice_value(x0 + 1, y0 + 1, channel, o);
    sum += octaves[o].weight * ((1 - fy) * top + fy * bottom);
  }
  return sum;
}

// image2(p + d) = image1(p) with d = (3, 2) pixels: the content moves right and down.
std::pair<io::Image, io::Image> synthetic_pair(int width, int height) {
  constexpr int kDx = 3, kDy = 2;
  io::Image first = io::make_image(width, height), second = io::make_image(width, height);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x)
      for (int c = 0; c < 3; ++c) {
        const size_t i = (size_t(y) * width + x) * 3 + c;
        first.rgb[i] = uint8_t(std::lround(255.0 * texture(x, y, c)));
        second.rgb[i] = uint8_t(std::lround(255.0 * texture(x - kDx, y - kDy, c)));
      }
  return {std::move(first), std::move(second)};
}

double median(std::vector<double> values) {
  std::sort(values.begin(), values.end());
  const size_t n = values.size();
  return n % 2 ? values[n / 2] : 0.5 * (values[n / 2 - 1] + values[n / 2]);
}

double mib(uint64_t bytes) {
  return double(bytes) / (1024.0 * 1024.0);
}

Status run(const Args& a) {
  auto context = rt::Context::create();
  if (!context.ok()) return context.error();
  rt::Context& ctx = **context;
  auto weights = raft::load_weights(a.weights);
  if (!weights.ok()) return weights.error();
  auto model = raft::Model::create(*context, *weights, a.precision);
  if (!model.ok()) return model.error();
  const rt::AllocatorStats after_model = ctx.allocator().stats();

  auto [image1, image2] = synthetic_pair(a.width, a.height);
  if (!a.save_pair.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(a.save_pair, ec);
    for (const auto& [image, name] : {std::pair{&image1, "image1.png"}, {&image2, "image2.png"}})
      if (auto s = io::write_png(std::filesystem::path(a.save_pair) / name, *image); !s.ok())
        return s;
  }
  const raft::HostImage host1{image1.rgb.data(), a.width, a.height};
  const raft::HostImage host2{image2.rgb.data(), a.width, a.height};
  raft::EstimateOptions options;
  options.iterations = a.iterations;
  options.corr = a.corr;
  options.profile_dispatches = a.profile;

  raft::Estimator estimator(*model);
  const char* arch = to_string(weights->arch);
  std::printf("device: %s\n", ctx.info().describe().c_str());
  std::printf("model: RAFT-%s, %dx%d, %d iterations, corr requested %s, %d timed runs\n", arch,
              a.width, a.height, a.iterations, to_string(a.corr), a.repeats);

  using Clock = std::chrono::steady_clock;
  const auto warm_start = Clock::now();
  auto warm = estimator.estimate(host1, host2, options);  // compiles pipelines, records, allocates
  if (!warm.ok()) return warm.error();
  const double warm_ms =
      std::chrono::duration<double, std::milli>(Clock::now() - warm_start).count();
  std::printf("warm-up frame (pipeline compilation included): %.1f ms wall\n", warm_ms);
  std::fflush(stdout);

  std::vector<std::string> stages;  // in the order the estimator reports them
  std::map<std::string, std::vector<double>> stage_ms;
  std::vector<double> total_ms, wall_ms;
  std::map<std::string, std::map<std::string, double>> profile;  // group -> shader -> mean ms
  struct OpTotals {
    double ms = 0, flops = 0;  // per frame
  };
  std::map<std::string, std::map<std::string, OpTotals>> ops;  // group -> kind of op
  CorrelationMode used = warm->corr_used;
  double flow_mean_u = 0, flow_mean_v = 0;
  for (int r = 0; r < a.repeats; ++r) {
    const auto start = Clock::now();
    auto result = estimator.estimate(host1, host2, options);
    const double wall = std::chrono::duration<double, std::milli>(Clock::now() - start).count();
    if (!result.ok()) return result.error();
    used = result->corr_used;
    double total = 0;
    std::string stage_group;
    for (const auto& t : result->timings) {
      if (t.label.rfind("dispatch ", 0) == 0) {  // --profile: one dispatch inside stage_group
        profile[stage_group][t.label.substr(9)] += t.milliseconds / a.repeats;
        continue;
      }
      if (t.label.rfind("op ", 0) == 0) {  // --profile: one op's dispatches
        OpTotals& o = ops[stage_group][t.label.substr(3)];
        o.ms += t.milliseconds / a.repeats;
        o.flops += t.flops / a.repeats;
        continue;
      }
      stage_group = t.label.rfind("iteration ", 0) == 0 ? "iterations" : t.label;
      if (!stage_ms.count(t.label)) stages.push_back(t.label);
      stage_ms[t.label].push_back(t.milliseconds);
      total += t.milliseconds;
    }
    total_ms.push_back(total);
    wall_ms.push_back(wall);
    std::printf("run %d: %.1f ms GPU, %.1f ms wall\n", r + 1, total, wall);
    std::fflush(stdout);
    // The mean flow over the frame: torchvision_bench.py prints the same number for the same
    // weights and pair, a cheap check that both sides ran the same model on the same input.
    const auto& f = result->flow;
    double su = 0, sv = 0;
    for (size_t i = 0; i + 1 < f.size(); i += 2) su += f[i], sv += f[i + 1];
    flow_mean_u = su / double(f.size() / 2);
    flow_mean_v = sv / double(f.size() / 2);
  }

  const rt::AllocatorStats stats = ctx.allocator().stats();
  nlohmann::ordered_json stages_json = nlohmann::ordered_json::object();
  std::vector<double> iteration_medians;
  std::printf("\nstage medians over %d runs (GPU ms):\n", a.repeats);
  for (const auto& s : stages) {
    const double m = median(stage_ms[s]);
    stages_json[s] = m;
    if (s.rfind("iteration ", 0) == 0) iteration_medians.push_back(m);
    std::printf("  %-14s %10.2f\n", s.c_str(), m);
  }
  nlohmann::ordered_json ops_json = nlohmann::ordered_json::object();
  const double peak = a.profile ? bench::fma_peak_gflops(ctx, 3) : 0.0;
  for (const auto& [group, shaders] : profile) {
    std::vector<std::pair<double, std::string>> rows;
    double sum = 0;
    for (const auto& [shader, ms] : shaders) rows.emplace_back(ms, shader), sum += ms;
    std::sort(rows.rbegin(), rows.rend());
    std::printf("\nprofile of %s (GPU ms per frame, summed over its dispatches): %.2f\n",
                group.c_str(), sum);
    for (const auto& [ms, shader] : rows)
      std::printf("  %-24s %10.2f  %5.1f%%\n", shader.c_str(), ms, 100.0 * ms / sum);
    // The same time by kind of op; GFLOP/s counts a conv's direct multiplies whatever
    // algorithm runs it, as vkflow_micro_bench does.
    std::vector<std::pair<OpTotals, std::string>> op_rows;
    double in_ops = 0;
    for (const auto& [name, o] : ops[group]) op_rows.emplace_back(o, name), in_ops += o.ms;
    std::sort(op_rows.begin(), op_rows.end(),
              [](const auto& x, const auto& y) { return x.first.ms > y.first.ms; });
    std::printf("  by kind of op (FMA peak %.1f GFLOP/s):\n", peak);
    for (const auto& [o, name] : op_rows) {
      const double gflops = o.ms > 0 ? o.flops / (o.ms * 1e6) : 0.0;
      if (o.flops > 0)
        std::printf("    %-34s %10.2f ms %8.2f GFLOP %7.1f GFLOP/s %5.1f%% of peak\n", name.c_str(),
                    o.ms, o.flops * 1e-9, gflops, 100.0 * gflops / peak);
      else
        std::printf("    %-34s %10.2f ms\n", name.c_str(), o.ms);
      ops_json[group][name] = {{"ms", o.ms}, {"gflop", o.flops * 1e-9}};
    }
    std::printf("    %-34s %10.2f ms\n", "(other dispatches)", std::max(0.0, sum - in_ops));
  }
  double iteration_mean = 0;
  for (double m : iteration_medians) iteration_mean += m;
  if (!iteration_medians.empty()) iteration_mean /= double(iteration_medians.size());
  const double gpu = median(total_ms), wall = median(wall_ms);
  std::printf("mean per iteration:   %.2f ms GPU\n", iteration_mean);
  std::printf("total per frame:      %.1f ms GPU (median), %.1f ms wall (median)\n", gpu, wall);
  // The spread after the warm-up frame: a steady state re-records and re-allocates nothing,
  // so the slowest frame stays near the median on an idle machine.
  const auto [fastest, slowest] = std::minmax_element(wall_ms.begin(), wall_ms.end());
  std::printf("wall per frame:       %.1f ms fastest, %.1f ms slowest (%.2fx the median)\n",
              *fastest, *slowest, *slowest / wall);
  std::printf("correlation mode:     %s\n", to_string(used));
  std::printf(
      "device memory:        %.1f MiB reserved in %llu blocks, %.1f MiB peak live "
      "(weights %.1f MiB)\n",
      mib(stats.reserved_bytes), (unsigned long long)stats.device_memory_allocations,
      mib(stats.peak_live_bytes), mib(after_model.peak_live_bytes));
  std::printf(
      "mean flow:            (%.2f, %.2f) px (the pair moves by (3, 2); trained weights "
      "find it)\n",
      flow_mean_u, flow_mean_v);

  nlohmann::ordered_json j;
  j["bench"] = "vkflow";
  j["model"] = std::string("raft_") + arch;
  j["device"] = ctx.info().name;
  j["height"] = a.height;
  j["width"] = a.width;
  j["iterations"] = a.iterations;
  j["repeats"] = a.repeats;
  j["corr"] = to_string(used);
  j["precision"] = to_string(a.precision);
  j["stages_ms"] = stages_json;
  j["iteration_mean_ms"] = iteration_mean;
  j["gpu_ms"] = gpu;
  j["wall_ms"] = wall;
  j["wall_slowest_ms"] = *slowest;
  j["warmup_wall_ms"] = warm_ms;
  j["reserved_bytes"] = stats.reserved_bytes;
  j["peak_live_bytes"] = stats.peak_live_bytes;
  j["weights_bytes"] = after_model.peak_live_bytes;
  j["device_memory_allocations"] = stats.device_memory_allocations;
  j["mean_flow"] = {flow_mean_u, flow_mean_v};
  if (a.profile) {
    j["fma_peak_gflops"] = peak;
    j["ops"] = ops_json;
  }
  std::printf("%s\n", j.dump().c_str());
  return {};
}

}  // namespace

int main(int argc, char** argv) {
  auto args = parse_args(argc, argv);
  if (!args.ok()) {
    std::fprintf(stderr, "vkflow_raft_bench: %s\n%s", args.error().message.c_str(), kUsage);
    return 2;
  }
  // run() reports errors as values; capture() adds whatever the runtime throws past them.
  Status status = capture([&] { unwrap(run(*args)); });
  if (!status.ok()) {
    std::fprintf(stderr, "vkflow_raft_bench: %s\n", status.error().message.c_str());
    return 1;
  }
  return 0;
}
