// Micro-benchmark: the device's FMA peak, conv2d and correlation-volume throughput at RAFT
// shapes, in one run.
// Prints GFLOP/s and the fraction of peak for each conv tiling, from GPU timestamps.
//   vkflow_micro_bench [--repeats N] [--only TEXT] [--profile]
// --only: the conv shapes whose name contains TEXT; --profile: GPU ms per shader of each conv.
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "bench_timing.hpp"
#include "raft/ops.hpp"
#include "runtime/transfer.hpp"
#include "vkflow_spirv.hpp"

using namespace vkflow;
using bench::fma_peak_gflops;
using bench::Settings;
using bench::time_ms;

namespace {

struct ConvShape {
  const char* name;
  int in_c, out_c, h, w, k;  // h, w: the output's size
  int stride = 1;
  double flops() const { return 2.0 * out_c * in_c * k * k * h * w; }
};

// Median GPU ms of one conv of shape `s` padded by k / 2 under tiling `t`.
double conv_ms(rt::Context& ctx, const Settings& settings, const ConvShape& s,
               const raft::ConvTiling& t) {
  const int in_h = s.h * s.stride, in_w = s.w * s.stride;
  auto x = std::vector<float>(size_t(s.in_c) * in_h * in_w, 0.1f);
  auto weight = std::vector<float>(size_t(s.out_c) * s.in_c * s.k * s.k, 0.01f);
  raft::DeviceTensor in = raft::make_tensor(ctx, 1, s.in_c, in_h, in_w, "in");
  rt::upload(ctx, in.buffer, x.data(), x.size() * 4);
  raft::DeviceTensor out = raft::make_tensor(ctx, 1, s.out_c, s.h, s.w, "out");
  raft::DeviceConv conv = raft::make_conv(ctx, weight, {}, s.out_c, s.in_c, s.k, s.k, s.stride,
                                          s.k / 2, s.k / 2, raft::Activation::kRelu, "bench", &t);
  return time_ms(ctx, settings, [&](rt::Sequence& seq) {
    raft::conv2d(ctx, seq, conv, {raft::all_of(in)}, raft::all_of(out));
  });
}

// Median GPU ms of the correlation volume of two C-channel maps of h x w (channel blocks),
// the second pooled `pooled` times, under tiling `t`.
double correlation_ms(rt::Context& ctx, const Settings& settings, int channels, int h, int w,
                      int pooled, const raft::CorrTiling& t) {
  const int h2 = h >> pooled, w2 = w >> pooled;
  auto f1 = std::vector<float>(size_t(channels) * h * w, 0.1f);
  raft::DeviceTensor a = raft::make_tensor(ctx, 1, channels, h, w, "f1");
  raft::DeviceTensor b = raft::make_tensor(ctx, 1, channels, h2, w2, "f2");
  rt::upload(ctx, a.buffer, f1.data(), f1.size() * 4);
  rt::upload(ctx, b.buffer, f1.data(), size_t(channels) * h2 * w2 * 4);
  raft::DeviceTensor corr =
      raft::make_tensor(ctx, h * w, 1, h2, w2, "corr", rt::MemoryKind::kDeviceRanged);
  return time_ms(ctx, settings, [&](rt::Sequence& seq) {
    raft::correlation_volume(ctx, seq, a, b, corr, true, 0, &t);
  });
}

}  // namespace

int main(int argc, char** argv) {
  Settings settings;
  std::string only;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--repeats") && i + 1 < argc) {
      settings.repeats = std::atoi(argv[++i]);
    } else if (!std::strcmp(argv[i], "--profile")) {
      settings.profile = true;
    } else if (!std::strcmp(argv[i], "--only") && i + 1 < argc) {
      only = argv[++i];
    } else {
      std::fprintf(stderr, "usage: vkflow_micro_bench [--repeats N] [--only TEXT] [--profile]\n");
      return 2;
    }
  }
  if (settings.repeats < 1) {
    std::fprintf(stderr, "vkflow_micro_bench: --repeats must be at least 1\n");
    return 2;
  }
  const auto selected = [&](const ConvShape& s) {
    return only.empty() || std::string(s.name).find(only) != std::string::npos;
  };

  auto created = rt::Context::create();
  if (!created.ok()) {
    std::fprintf(stderr, "vkflow_micro_bench: %s\n", created.error().message.c_str());
    return 1;
  }
  rt::Context& ctx = **created;
  std::printf("device: %s\n", ctx.info().describe().c_str());

  auto result = capture([&] {
    const double peak = fma_peak_gflops(ctx, settings.repeats);
    std::printf("fma peak: %.1f GFLOP/s\n", peak);

    // RAFT-large at 440x1024 (1/8 grid 55x128): the motion encoder's 3x3 and the 1x1 corr conv.
    const ConvShape shapes[] = {{"conv3x3 256->192 @55x128", 256, 192, 55, 128, 3},
                                {"conv1x1 324->256 @55x128", 324, 256, 55, 128, 1}};
    const raft::ConvTiling tilings[] = {{16, 1, 64, false, false}, {16, 1, 64, true, false},
                                        {16, 1, 16, true, true},   {16, 1, 32, true, true},
                                        {16, 1, 64, true, true},   {8, 1, 64, true, true}};
    for (const auto& s : shapes) {
      if (!selected(s)) continue;
      const auto def = raft::default_conv_tiling(ctx.info(), s.k, s.k, 1, s.in_c, s.out_c);
      for (const auto& t : tilings) {
        const double ms = conv_ms(ctx, settings, s, t);
        const double gflops = s.flops() / (ms * 1e6);
        const bool is_default = t.algorithm == def.algorithm && t.pixels == def.pixels &&
                                t.oc_vecs == def.oc_vecs && t.workgroup == def.workgroup &&
                                t.texel_loads == def.texel_loads && t.oc_lanes == def.oc_lanes;
        std::printf(
            "%s  %s loads, lanes over %s, tile %2ux%u, wg %3u: %8.2f ms  %6.1f GFLOP/s  "
            "%5.1f%% of peak%s\n",
            s.name, t.texel_loads ? "texel  " : "storage", t.oc_lanes ? "channels" : "pixels  ",
            t.pixels, 4 * t.oc_vecs, t.workgroup, ms, gflops, 100.0 * gflops / peak,
            is_default ? "  (default)" : "");
      }
    }

    // Every 3x3 conv shape of RAFT-small and RAFT-large at 440x1024 (the size is the output's),
    // direct against Winograd F(4,3); GFLOP/s counts the direct multiplies for both.
    const ConvShape raft_3x3[] = {{"small enc 8->8     @220x512", 8, 8, 220, 512, 3},
                                  {"small enc s2 16->16 @110x256", 16, 16, 110, 256, 3, 2},
                                  {"small enc 16->16   @110x256", 16, 16, 110, 256, 3},
                                  {"small enc s2 24->24 @55x128", 24, 24, 55, 128, 3, 2},
                                  {"small enc 24->24   @55x128 ", 24, 24, 55, 128, 3},
                                  {"small flow 64->32  @55x128 ", 64, 32, 55, 128, 3},
                                  {"small motion 128->80 @55x128", 128, 80, 55, 128, 3},
                                  {"small gru zr 242->192 @55x128", 242, 192, 55, 128, 3},
                                  {"small gru q 242->96 @55x128", 242, 96, 55, 128, 3},
                                  {"small head 96->128 @55x128", 96, 128, 55, 128, 3},
                                  {"small head 128->2  @55x128 ", 128, 2, 55, 128, 3},
                                  {"large enc 64->64   @220x512", 64, 64, 220, 512, 3},
                                  {"large enc 96->96   @110x256", 96, 96, 110, 256, 3},
                                  {"large enc 128->128 @55x128 ", 128, 128, 55, 128, 3},
                                  {"large corr 256->192 @55x128", 256, 192, 55, 128, 3},
                                  {"large flow 128->64 @55x128 ", 128, 64, 55, 128, 3},
                                  {"large motion 256->126 @55x128", 256, 126, 55, 128, 3},
                                  {"large head 128->256 @55x128", 128, 256, 55, 128, 3},
                                  {"large head 256->2  @55x128 ", 256, 2, 55, 128, 3},
                                  {"large enc s2 64->96 @110x256", 64, 96, 110, 256, 3, 2},
                                  {"large enc s2 96->128 @55x128", 96, 128, 55, 128, 3, 2}};
    std::printf("\n3x3 convs at RAFT shapes (440x1024; s2: stride 2): direct | Winograd F(4,3)\n");
    for (const auto& s : raft_3x3) {
      if (!selected(s)) continue;
      const auto def = raft::default_conv_tiling(ctx.info(), 3, 3, s.stride, s.in_c, s.out_c);
      const double flops = s.flops();
      double ms[2];
      for (int a = 0; a < 2; ++a) {
        raft::ConvTiling t = def;
        t.algorithm = a ? raft::ConvAlgorithm::kWinograd : raft::ConvAlgorithm::kDirect;
        ms[a] = conv_ms(ctx, settings, s, t);
      }
      std::printf("%-30s %8.2f ms %5.1f%% of peak | %8.2f ms %6.1f%% of peak  x%.2f%s\n", s.name,
                  ms[0], 100.0 * flops / (ms[0] * 1e6) / peak, ms[1],
                  100.0 * flops / (ms[1] * 1e6) / peak, ms[0] / ms[1],
                  def.algorithm == raft::ConvAlgorithm::kWinograd ? "  (default Winograd)"
                                                                  : "  (default direct)");
    }

    // The encoders' other convs (default tilings): the 7x7 stride-2 stems and RAFT-small's
    // 1x1 bottleneck convs at 440x1024.
    const ConvShape encoder_convs[] = {{"small stem 7x7 s2 3->32 @220x512", 3, 32, 220, 512, 7, 2},
                                       {"large stem 7x7 s2 3->64 @220x512", 3, 64, 220, 512, 7, 2},
                                       {"small 1x1 32->8 @220x512", 32, 8, 220, 512, 1},
                                       {"small 1x1 8->32 @220x512", 8, 32, 220, 512, 1},
                                       {"small 1x1 s2 32->64 @110x256", 32, 64, 110, 256, 1, 2},
                                       {"small 1x1 64->16 @110x256", 64, 16, 110, 256, 1}};
    std::printf("\nThe encoders' other convs (default tilings)\n");
    for (const auto& s : encoder_convs) {
      if (!selected(s)) continue;
      const auto def = raft::default_conv_tiling(ctx.info(), s.k, s.k, s.stride, s.in_c, s.out_c);
      const double ms = conv_ms(ctx, settings, s, def);
      std::printf("%-34s %8.2f ms %5.1f%% of peak\n", s.name, ms,
                  100.0 * s.flops() / (ms * 1e6) / peak);
    }

    // Winograd's products under other tilings (tiles x blocks of 4 output channels per
    // invocation, workgroup width) at the two heaviest 3x3 shapes.
    struct GemmTiling {
      uint32_t tiles, oc_vecs, workgroup;
    };
    const GemmTiling gemm_tilings[] = {
        {4, 4, 8},  {4, 4, 16},  {4, 4, 4},  {8, 2, 16}, {8, 2, 8},  {16, 1, 16}, {4, 2, 16},
        {8, 3, 16}, {12, 2, 16}, {8, 4, 16}, {6, 2, 16}, {8, 4, 8},  {4, 8, 8},   {2, 8, 8},
        {4, 6, 8},  {4, 8, 16},  {8, 8, 8},  {6, 8, 8},  {4, 12, 8}, {2, 16, 8}};
    std::printf("\nWinograd products, tiles x output vec4s per invocation, workgroup\n");
    for (const auto& s : {raft_3x3[5], raft_3x3[12]}) {
      if (!selected(s)) continue;
      for (const auto& g : gemm_tilings) {
        raft::ConvTiling t = raft::default_conv_tiling(ctx.info(), 3, 3, 1, s.in_c, s.out_c);
        t.algorithm = raft::ConvAlgorithm::kWinograd;
        t.gemm_tiles = g.tiles;
        t.gemm_oc_vecs = g.oc_vecs;
        t.gemm_workgroup = g.workgroup;
        const double ms = conv_ms(ctx, settings, s, t);
        std::printf("%-30s %2ux%u wg %2u%s: %8.2f ms %6.1f%% of peak\n", s.name, g.tiles, g.oc_vecs,
                    g.workgroup, raft::shuffles_weights(ctx.info(), t) ? " shuffled" : "         ",
                    ms, 100.0 * s.flops() / (ms * 1e6) / peak);
      }
    }

    // The correlation volume's product (channel blocks; level l: the product with the map
    // pooled l times) at 440x1024 for RAFT-small (128 channels) and RAFT-large (256).
    const raft::CorrTiling corr_tilings[] = {
        {8, 8, 16, false},  {40, 8, 16, false}, {8, 8, 16, true}, {16, 8, 16, true},
        {32, 8, 16, true},  {40, 8, 16, true},  {40, 8, 8, true}, {48, 6, 16, true},
        {24, 10, 16, true}, {64, 8, 16, true}};
    const raft::CorrTiling corr_default = raft::default_corr_tiling(ctx.info());
    std::printf("\ncorrelation volume @55x128, rows x columns per invocation, workgroup\n");
    for (int channels : {128, 256})
      for (int pooled : {0, 1, 2, 3}) {
        char name[64];
        std::snprintf(name, sizeof name, "corr volume %d ch level %d", channels, pooled);
        if (!only.empty() && std::string(name).find(only) == std::string::npos) continue;
        const double flops = 2.0 * channels * (55.0 * 128) * ((55 >> pooled) * (128 >> pooled));
        for (const auto& t : corr_tilings) {
          const double ms = correlation_ms(ctx, settings, channels, 55, 128, pooled, t);
          std::printf("%-26s %2ux%u wg %2u%s: %8.2f ms %6.1f%% of peak%s\n", name, t.rows,
                      t.columns, t.workgroup,
                      raft::shuffles_rows(ctx.info(), t) ? " shuffled" : "         ", ms,
                      100.0 * flops / (ms * 1e6) / peak, t == corr_default ? "  (default)" : "");
        }
      }
  });
  if (!result.ok()) {
    std::fprintf(stderr, "vkflow_micro_bench: %s\n", result.error().message.c_str());
    return 1;
  }
  return 0;
}
