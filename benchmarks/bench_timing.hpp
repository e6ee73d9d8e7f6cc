// Timing helpers shared by the benchmarks: the median GPU time of a recorded sequence and the
// device's measured FMA peak, the yardstick of every "% of peak".
#pragma once

#include <algorithm>
#include <cstdio>
#include <map>
#include <string>
#include <vector>

#include "runtime/context.hpp"
#include "runtime/sequence.hpp"
#include "vkflow_spirv.hpp"

namespace vkflow::bench {

// Set by --profile: the convs print their GPU ms per shader (from the last submission).
struct Settings {
  int repeats = 5;
  bool profile = false;
};

// Median GPU milliseconds of `repeats` submissions of one recorded sequence.
template <class Record>
double time_ms(rt::Context& ctx, const Settings& settings, Record&& record) {
  const int repeats = settings.repeats;
  rt::Sequence seq(ctx);
  seq.begin(settings.profile);
  seq.begin_label("work");
  record(seq);
  seq.end_label();
  seq.end();
  seq.submit_and_wait();  // warm-up: pipeline compilation happens at the first dispatch
  std::vector<double> ms;
  for (int i = 0; i < repeats; ++i) {
    seq.submit_and_wait();
    ms.push_back(seq.timings().at(0).milliseconds);
  }
  if (settings.profile) {
    std::map<std::string, double> per_shader;
    for (const auto& t : seq.timings())
      if (t.label.rfind("dispatch ", 0) == 0) per_shader[t.label.substr(9)] += t.milliseconds;
    for (const auto& [shader, shader_ms] : per_shader)
      std::printf("    %-32s %8.2f ms\n", shader.c_str(), shader_ms);
  }
  std::sort(ms.begin(), ms.end());
  return ms[ms.size() / 2];
}

// GFLOP/s of chains of vec4 FMAs with no memory traffic, the most the device computes.
inline double fma_peak_gflops(rt::Context& ctx, int repeats) {
  const Settings settings{repeats, false};
  constexpr uint32_t kInvocations = 64 * 1024, kIterations = 2048;
  rt::Buffer sink = ctx.allocator().create(kInvocations * 16, rt::MemoryKind::kDevice, "sink");
  const auto& p =
      ctx.pipelines().get({"fma_peak", shaders::spirv_fma_peak(), 1, 8, {64, 1, 1}, {}});
  struct {
    uint32_t iterations;
    float seed;
  } push{kIterations, 0.5f};
  const double ms = time_ms(ctx, settings, [&](rt::Sequence& seq) {
    seq.dispatch(p, {rt::out(sink)}, rt::Sequence::bytes_of(push), {kInvocations / 64, 1, 1});
  });
  const double flops = 2.0 * 4 * 8 * double(kIterations) * kInvocations;  // 8 vec4 FMA chains
  return flops / (ms * 1e6);
}

}  // namespace vkflow::bench
