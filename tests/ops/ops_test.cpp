// Every RAFT operator's shader against the scalar reference, on random data at odd shapes and
// at RAFT's real shapes for a small image. Tolerances are per op, in the form
// |gpu - ref| <= atol + rtol * |ref|, and each says why.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <random>

#include "raft/ops.hpp"
#include "raft/reference/reference.hpp"
#include "runtime/transfer.hpp"
#include "support/test_support.hpp"
#include "support/vulkan_fixture.hpp"

namespace vkflow::raft {
namespace {

namespace ref = vkflow::reference;
using testing::random_floats;

ref::Tensor random_tensor(int n, int c, int h, int w, uint32_t seed, float lo = -1.f,
                          float hi = 1.f) {
  ref::Tensor t(n, c, h, w);
  t.data = random_floats(t.size(), seed, lo, hi);
  return t;
}

// coords1 = grid + U(-5, 5) on an h x w map.
ref::Tensor random_coords(int h, int w, uint32_t seed) {
  ref::Tensor coords(1, 2, h, w);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> flow(-5.f, 5.f);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      coords.at(0, 0, y, x) = float(x) + flow(rng);
      coords.at(0, 1, y, x) = float(y) + flow(rng);
    }
  return coords;
}

struct Tolerance {
  double atol, rtol;
};

void expect_close(const std::vector<float>& got, const std::vector<float>& want, Tolerance tol,
                  const std::string& what) {
  ASSERT_EQ(got.size(), want.size()) << what;
  double worst = 0;
  size_t worst_i = 0, bad = 0;
  for (size_t i = 0; i < got.size(); ++i) {
    const double err = std::abs(double(got[i]) - double(want[i]));
    const double excess = err - (tol.atol + tol.rtol * std::abs(double(want[i])));
    if (!(excess <= 0)) ++bad;  // also catches NaN
    if (!(err <= worst)) {
      worst = err;
      worst_i = i;
    }
  }
  EXPECT_EQ(bad, 0u) << what << ": " << bad << " of " << got.size()
                     << " values out of tolerance; worst |diff| " << worst << " at " << worst_i
                     << " (got " << got[worst_i] << ", want " << want[worst_i] << ")";
}

class OpsTest : public testing::VulkanTest {
 protected:
  // A kept Winograd input V of `blocks` channel blocks for conv's kernel on a 1×h×w map.
  DeviceTensor kept_input_buffer(const DeviceConv& conv, int h, int w, int blocks) {
    const uint64_t bytes = winograd_input_bytes(ctx(), conv, 1, h, w, blocks);
    EXPECT_GT(bytes, 0u) << "V does not fit";
    return make_tensor(ctx(), 1, int(std::max<uint64_t>(bytes, 4) / 4), 1, 1, "v");
  }
  DeviceTensor upload(const ref::Tensor& t, const std::string& name) {
    DeviceTensor d = make_tensor(ctx(), t.n, t.c, t.h, t.w, name);
    rt::upload(ctx(), d.buffer, t.data.data(), t.size() * sizeof(float));
    return d;
  }
  std::vector<float> download(const DeviceTensor& d) {
    if (!d.half) return rt::download_floats(ctx(), d.buffer, d.elements());
    std::vector<uint16_t> bits(d.elements());
    rt::download(ctx(), d.buffer, bits.data(), bits.size() * sizeof(uint16_t));
    std::vector<float> values(bits.size());
    for (size_t i = 0; i < bits.size(); ++i) values[i] = half_to_float(bits[i]);
    return values;
  }
  // A 16-bit tensor holding t's values rounded to binary16 (t is rounded in place, so a
  // reference computed from it sees exactly what the device reads).
  DeviceTensor upload_half(ref::Tensor& t, const std::string& name) {
    DeviceTensor d = make_tensor(ctx(), t.n, t.c, t.h, t.w, name, rt::MemoryKind::kDevice, true);
    std::vector<uint16_t> bits(t.size());
    for (size_t i = 0; i < bits.size(); ++i) {
      bits[i] = float_to_half(t.data[i]);
      t.data[i] = half_to_float(bits[i]);
    }
    rt::upload(ctx(), d.buffer, bits.data(), bits.size() * sizeof(uint16_t));
    return d;
  }
  // Round to nearest even, normal and subnormal range (the tests stay far below overflow).
  static uint16_t float_to_half(float f) {
    uint32_t x = 0;
    std::memcpy(&x, &f, sizeof x);
    const uint32_t sign = (x >> 16) & 0x8000u;
    const int exponent = int((x >> 23) & 0xffu) - 127 + 15;
    uint32_t mantissa = x & 0x7fffffu;
    int shift = 13;
    uint32_t base = uint32_t(exponent) << 10;
    if (exponent <= 0) {  // subnormal: the implicit bit joins the mantissa
      if (exponent < -10) return uint16_t(sign);
      mantissa |= 0x800000u;
      shift = 14 - exponent;
      base = 0;
    }
    uint32_t h = base | (mantissa >> shift);
    const uint32_t rest = mantissa & ((1u << shift) - 1u), half_way = 1u << (shift - 1);
    if (rest > half_way || (rest == half_way && (h & 1u))) ++h;  // a carry moves the exponent
    return uint16_t(sign | h);
  }
  // IEEE binary16 to float, written out here so the test does not trust the device's reading.
  static float half_to_float(uint16_t h) {
    const int sign = h >> 15, exponent = (h >> 10) & 0x1f, mantissa = h & 0x3ff;
    const float magnitude = exponent == 0    ? std::ldexp(float(mantissa), -24)
                            : exponent == 31 ? (mantissa ? NAN : INFINITY)
                                             : std::ldexp(float(mantissa | 0x400), exponent - 25);
    return sign ? -magnitude : magnitude;
  }
  // The pyramid of f1, f2 built from channel blocks and written in ranges of a 16 KiB binding
  // (several ranges), 16-bit or not, and its texel lookup at coords: the four levels and the
  // lookup, downloaded.
  // The packed product of two 32-channel h x w maps under each tiling, against the reference.
  void packed_tilings_match_reference(int h, int w);
  std::vector<std::vector<float>> packed_pyramid(const ref::Tensor& f1, const ref::Tensor& f2,
                                                 const ref::Tensor& coords, int radius, bool half) {
    const int c = f1.c, h = f1.h, w = f1.w, side = 2 * radius + 1;
    DeviceTensor d1 = upload(f1, "f1"), dcoords = upload(coords, "coords");
    DeviceTensor b1 = make_tensor(ctx(), 1, c, h, w, "b1");
    // As raft::CorrBlock builds it: level l from f2 pooled l times.
    std::vector<DeviceTensor> maps, blocks, levels;
    maps.push_back(upload(f2, "f2"));
    for (int l = 0; l < 4; ++l) {
      if (l > 0)
        maps.push_back(make_tensor(ctx(), 1, c, maps.back().h / 2, maps.back().w / 2, "f2 pooled"));
      blocks.push_back(make_tensor(ctx(), 1, c, maps.back().h, maps.back().w, "b2"));
      levels.push_back(make_tensor(ctx(), h * w, 1, maps.back().h, maps.back().w, "corr",
                                   rt::MemoryKind::kDevice, half));
    }
    DeviceTensor out = make_tensor(ctx(), 1, 4 * side * side, h, w, "lookup");
    constexpr uint64_t kBinding = 16 << 10;
    run([&](rt::Sequence& seq) {
      pack_channel_blocks(ctx(), seq, d1, b1);
      for (int l = 0; l < 4; ++l) {
        if (l > 0) avg_pool2x2(ctx(), seq, maps[l - 1], maps[l]);
        pack_channel_blocks(ctx(), seq, maps[l], blocks[l]);
        correlation_volume(ctx(), seq, b1, blocks[l], levels[l], true, kBinding);
      }
      corr_lookup_volume(ctx(), seq, {&levels[0], &levels[1], &levels[2], &levels[3]}, dcoords,
                         radius, all_of(out), true);
    });
    std::vector<std::vector<float>> result;
    for (const DeviceTensor& level : levels) result.push_back(download(level));
    result.push_back(download(out));
    return result;
  }
  template <class Record>
  void run(Record&& record) {
    rt::Sequence seq(ctx());
    seq.begin();
    record(seq);
    seq.end();
    seq.submit_and_wait();
  }
};

// ---- conv2d -------------------------------------------------------------------------------

struct ConvCase {
  std::string name;
  int n, h, w;
  std::vector<int> in_channels;  // one entry per concatenated input
  int out_c, kh, kw, stride, pad_y, pad_x;
  ref::Activation act;
  bool winograd = false;  // forced; otherwise the device's default algorithm
};

void PrintTo(const ConvCase& c, std::ostream* os) {
  *os << c.name;
}

Activation to_gpu(ref::Activation a) {
  return static_cast<Activation>(a);
}

class ConvTest : public OpsTest, public ::testing::WithParamInterface<ConvCase> {};

TEST_P(ConvTest, MatchesReference) {
  const ConvCase& c = GetParam();
  int in_c = 0;
  for (int ch : c.in_channels) in_c += ch;
  std::vector<ref::Tensor> inputs;
  for (size_t i = 0; i < c.in_channels.size(); ++i)
    inputs.push_back(random_tensor(c.n, c.in_channels[i], c.h, c.w, 100 + uint32_t(i)));
  // Weights scaled like a trained layer (uniform with variance 1/fan_in).
  const float bound = std::sqrt(3.f / float(in_c * c.kh * c.kw));
  auto weight = random_floats(size_t(c.out_c) * in_c * c.kh * c.kw, 7, -bound, bound);
  auto bias = random_floats(c.out_c, 8, -0.5f, 0.5f);

  std::vector<const ref::Tensor*> ptrs;
  for (auto& t : inputs) ptrs.push_back(&t);
  ref::Conv2dParams params{c.stride, c.pad_y, c.pad_x, c.act};
  ref::Tensor want = ref::conv2d(ptrs, weight, bias, c.out_c, c.kh, c.kw, params);

  std::vector<DeviceTensor> dev;
  for (size_t i = 0; i < inputs.size(); ++i)
    dev.push_back(upload(inputs[i], "in" + std::to_string(i)));
  ConvTiling tiling = default_conv_tiling(ctx().info(), c.kh, c.kw, c.stride, in_c, c.out_c);
  if (c.winograd) tiling.algorithm = ConvAlgorithm::kWinograd;
  DeviceConv conv = make_conv(ctx(), weight, bias, c.out_c, in_c, c.kh, c.kw, c.stride, c.pad_y,
                              c.pad_x, to_gpu(c.act), c.name, &tiling);
  DeviceTensor out = make_tensor(ctx(), want.n, want.c, want.h, want.w, "out");
  run([&](rt::Sequence& seq) {
    if (dev.size() == 1) conv2d(ctx(), seq, conv, {all_of(dev[0])}, all_of(out));
    if (dev.size() == 2) conv2d(ctx(), seq, conv, {all_of(dev[0]), all_of(dev[1])}, all_of(out));
    if (dev.size() == 3)
      conv2d(ctx(), seq, conv, {all_of(dev[0]), all_of(dev[1]), all_of(dev[2])}, all_of(out));
  });
  // fp32 sums of up to ~3000 products of O(1/sqrt(fan_in)) terms against a double reference:
  // rounding grows like sqrt(K)·eps·|partial sums|, ~1e-5 here; 1e-4 leaves margin without
  // hiding an indexing error (which moves values by O(0.1)).
  expect_close(download(out), want.data, {1e-4, 1e-4}, c.name);
}

INSTANTIATE_TEST_SUITE_P(
    Shapes, ConvTest,
    ::testing::Values(
        ConvCase{"k3_odd", 1, 13, 29, {3}, 5, 3, 3, 1, 1, 1, ref::Activation::kNone},
        ConvCase{"k1_relu", 1, 13, 29, {7}, 19, 1, 1, 1, 0, 0, ref::Activation::kRelu},
        ConvCase{"k7_s2_stem", 2, 37, 41, {3}, 16, 7, 7, 2, 3, 3, ref::Activation::kNone},
        ConvCase{"k1x5", 1, 11, 23, {9}, 6, 1, 5, 1, 0, 2, ref::Activation::kSigmoid},
        ConvCase{"k5x1", 1, 11, 23, {9}, 6, 5, 1, 1, 2, 0, ref::Activation::kTanh},
        ConvCase{"k3_s2", 2, 17, 31, {6}, 10, 3, 3, 2, 1, 1, ref::Activation::kRelu},
        // Stride 2 through Winograd over the input's phases (GPUs' default from 32 channels;
        // odd sizes: the last phase row and column are partly outside the image).
        ConvCase{
            "k3_s2_winograd", 2, 19, 29, {40, 24}, 36, 3, 3, 2, 1, 1, ref::Activation::kRelu, true},
        // Rows of whole vec4 texels (widths that are multiples of 4), the loads starting before
        // the x padding: 3x3 at strides 1 and 2, 1x5 (2 columns of padding), the 7x7 stem (3).
        ConvCase{"k3_rows", 1, 13, 28, {5, 3}, 7, 3, 3, 1, 1, 1, ref::Activation::kRelu},
        ConvCase{"k3_s2_rows", 2, 17, 32, {6}, 10, 3, 3, 2, 1, 1, ref::Activation::kRelu},
        ConvCase{"k1x5_rows", 1, 11, 24, {9}, 6, 1, 5, 1, 0, 2, ref::Activation::kSigmoid},
        ConvCase{"k7_s2_rows", 1, 37, 44, {3}, 16, 7, 7, 2, 3, 3, ref::Activation::kNone},
        // Fewer outputs than a block of 4 (only those channels multiplied): 1 and 3.
        ConvCase{"k3_one_output", 1, 13, 24, {9}, 1, 3, 3, 1, 1, 1, ref::Activation::kNone},
        ConvCase{"k3_three_outputs", 1, 13, 29, {9}, 3, 3, 3, 1, 1, 1, ref::Activation::kTanh},
        ConvCase{"k1_s2_skip", 2, 17, 31, {6}, 12, 1, 1, 2, 0, 0, ref::Activation::kNone},
        ConvCase{"k3_no_pad", 1, 9, 12, {4}, 3, 3, 3, 1, 0, 0, ref::Activation::kNone},
        ConvCase{"concat3_gru", 1, 10, 14, {5, 3, 6}, 9, 3, 3, 1, 1, 1, ref::Activation::kSigmoid},
        ConvCase{"concat2", 1, 10, 14, {2, 7}, 4, 7, 7, 1, 3, 3, ref::Activation::kRelu},
        // RAFT-small and RAFT-large layer shapes at a 128×160 input (1/8: 16×20).
        ConvCase{
            "small_gru", 1, 16, 20, {96, 64, 82}, 96, 3, 3, 1, 1, 1, ref::Activation::kSigmoid},
        ConvCase{"large_corr2", 1, 16, 20, {256}, 192, 3, 3, 1, 1, 1, ref::Activation::kRelu},
        ConvCase{"large_gru_1x5",
                 1,
                 16,
                 20,
                 {128, 128, 128},
                 128,
                 1,
                 5,
                 1,
                 0,
                 2,
                 ref::Activation::kTanh},
        ConvCase{"large_corr1", 1, 16, 20, {324}, 256, 1, 1, 1, 0, 0, ref::Activation::kRelu},
        ConvCase{"mask_1x1", 1, 16, 20, {256}, 576, 1, 1, 1, 0, 0, ref::Activation::kNone},
        ConvCase{"flow_head2", 1, 16, 20, {128}, 2, 3, 3, 1, 1, 1, ref::Activation::kNone},
        ConvCase{"stem_small", 2, 128, 160, {3}, 32, 7, 7, 2, 3, 3, ref::Activation::kNone}),
    [](const auto& param_info) { return param_info.param.name; });

TEST_F(OpsTest, ConvReadsAndWritesChannelSlices) {
  // Inputs are channel ranges of larger tensors; the output lands in a channel range.
  ref::Tensor big_a = random_tensor(1, 10, 9, 11, 1), big_b = random_tensor(1, 6, 9, 11, 2);
  ref::Tensor part_a(1, 4, 9, 11), part_b(1, 2, 9, 11);
  for (int c = 0; c < 4; ++c)
    for (int y = 0; y < 9; ++y)
      for (int x = 0; x < 11; ++x) part_a.at(0, c, y, x) = big_a.at(0, 3 + c, y, x);
  for (int c = 0; c < 2; ++c)
    for (int y = 0; y < 9; ++y)
      for (int x = 0; x < 11; ++x) part_b.at(0, c, y, x) = big_b.at(0, 4 + c, y, x);
  auto weight = random_floats(5 * 6 * 9, 3, -0.3f, 0.3f);
  auto bias = random_floats(5, 4);
  ref::Tensor want = ref::conv2d({&part_a, &part_b}, weight, bias, 5, 3, 3, {1, 1, 1});

  DeviceTensor a = upload(big_a, "a"), b = upload(big_b, "b");
  DeviceTensor out = make_tensor(ctx(), 1, 9, 9, 11, "out");
  rt::upload(ctx(), out.buffer, std::vector<float>(out.elements(), -7.f).data(),
             out.elements() * 4);
  DeviceConv conv = make_conv(ctx(), weight, bias, 5, 6, 3, 3, 1, 1, 1, Activation::kNone, "slice");
  run([&](rt::Sequence& seq) {
    conv2d(ctx(), seq, conv, {slice(a, 3, 4), slice(b, 4, 2)}, slice(out, 2, 5));
  });
  auto got = download(out);
  const size_t plane = 9 * 11;
  std::vector<float> got_slice(got.begin() + 2 * plane, got.begin() + 7 * plane);
  expect_close(got_slice, want.data, {1e-5, 1e-5}, "slice");  // 54-term sums
  for (size_t i = 0; i < 2 * plane; ++i) ASSERT_EQ(got[i], -7.f) << "channel before the slice";
  for (size_t i = 7 * plane; i < got.size(); ++i) ASSERT_EQ(got[i], -7.f) << "channel after";
}

// The end of a residual block in the conv's own pass: relu(residual + relu(conv(x))), against
// the reference conv followed by the reference add + ReLU, for the direct kernel (1x1 and 3x3)
// and Winograd (3x3), texel and storage loads.
TEST_F(OpsTest, ConvAddsAResidual) {
  const int h = 12, w = 20, in_c = 6, out_c = 10;
  const ref::Tensor x = random_tensor(1, in_c, h, w, 421), res = random_tensor(1, out_c, h, w, 422);
  DeviceTensor dx = upload(x, "x"), dres = upload(res, "residual");
  for (const int k : {1, 3})
    for (const ConvAlgorithm algorithm : {ConvAlgorithm::kDirect, ConvAlgorithm::kWinograd})
      for (const bool texel : {true, false}) {
        if (k == 1 && algorithm == ConvAlgorithm::kWinograd) continue;
        const std::string what = std::to_string(k) + "x" + std::to_string(k) +
                                 (algorithm == ConvAlgorithm::kWinograd ? " Winograd" : " direct") +
                                 (texel ? " texel" : " storage");
        const float bound = std::sqrt(3.f / float(in_c * k * k));
        auto weights = random_floats(size_t(out_c) * in_c * k * k, 423, -bound, bound);
        auto bias = random_floats(out_c, 424);
        const ref::Tensor conv_out = ref::conv2d({&x}, weights, bias, out_c, k, k,
                                                 {1, k / 2, k / 2, ref::Activation::kRelu});
        const ref::Tensor want = ref::add_relu(res, conv_out);
        ConvTiling t = default_conv_tiling(ctx().info(), k, k, 1, in_c, out_c);
        t.algorithm = algorithm;
        t.texel_loads = texel;
        DeviceConv conv = make_conv(ctx(), weights, bias, out_c, in_c, k, k, 1, k / 2, k / 2,
                                    Activation::kRelu, "conv", &t);
        DeviceTensor out = make_tensor(ctx(), 1, out_c, h, w, "out");
        run([&](rt::Sequence& seq) { conv2d(ctx(), seq, conv, {all_of(dx)}, all_of(out), &dres); });
        // The conv's bound (sums of <= 54 products) plus one rounded add.
        expect_close(download(out), want.data, {1e-5, 1e-5}, what);
      }
}

TEST_F(OpsTest, ConvRejectsMismatchedChannels) {
  DeviceTensor a = make_tensor(ctx(), 1, 4, 8, 8, "a"), out = make_tensor(ctx(), 1, 2, 8, 8, "o");
  DeviceConv conv = make_conv(ctx(), std::vector<float>(2 * 5 * 9, 0.f), {}, 2, 5, 3, 3, 1, 1, 1,
                              Activation::kNone, "bad");
  rt::Sequence seq(ctx());
  seq.begin();
  auto r = capture([&] { conv2d(ctx(), seq, conv, {all_of(a)}, all_of(out)); });
  seq.end();
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(r.error().message.find("channels"), std::string::npos);
}

// ---- normalisation and pointwise ------------------------------------------------------------

TEST_F(OpsTest, InstanceNormMatchesReference) {
  for (bool relu : {false, true}) {
    for (auto shape : {std::array<int, 4>{2, 7, 13, 29}, std::array<int, 4>{2, 64, 64, 80}}) {
      ref::Tensor x = random_tensor(shape[0], shape[1], shape[2], shape[3], 11, -3.f, 5.f);
      ref::Tensor want = ref::instance_norm(x, relu);
      DeviceTensor d = upload(x, "x");
      run([&](rt::Sequence& seq) { instance_norm(ctx(), seq, d, relu); });
      // Outputs are O(1); float mean/variance over ≤ 5120 values with a tree reduction err
      // by ~1e-6 relative.
      expect_close(download(d), want.data, {2e-5, 2e-5}, relu ? "norm+relu" : "norm");

      // A residual block's end in the same pass: relu(residual + norm(x)); the add rounds once
      // more, far inside the tolerance.
      ref::Tensor residual = random_tensor(shape[0], shape[1], shape[2], shape[3], 12, -2.f, 2.f);
      DeviceTensor dx = upload(x, "x2"), dr = upload(residual, "residual");
      run([&](rt::Sequence& seq) { instance_norm(ctx(), seq, dx, relu, kInstanceNormEps, &dr); });
      expect_close(download(dx), ref::add_relu(residual, want).data, {2e-5, 2e-5},
                   relu ? "norm+relu+residual" : "norm+residual");
    }
  }
}

// The variance comes from one pass of sums shifted by a value of the plane: a plane far from
// zero (1000 ± 1, where a raw sum of squares would cancel to noise) still matches the double
// reference. The shifted values are exact (Sterbenz); the mean, rounded at 1000, is off by up
// to 3e-5, which the 1/σ ≈ 1.7 scale makes ≤ 5e-5: the bound is 1e-4. Both the vec4 (64×80)
// and the scalar (13×29) kernels.
TEST_F(OpsTest, InstanceNormOfAPlaneFarFromZero) {
  for (auto shape : {std::array<int, 4>{1, 3, 13, 29}, std::array<int, 4>{1, 3, 64, 80}}) {
    ref::Tensor x = random_tensor(shape[0], shape[1], shape[2], shape[3], 13, 999.f, 1001.f);
    const ref::Tensor want = ref::instance_norm(x, false);
    DeviceTensor d = upload(x, "x");
    run([&](rt::Sequence& seq) { instance_norm(ctx(), seq, d, false); });
    expect_close(download(d), want.data, {1e-4, 1e-4},
                 "plane of " + std::to_string(shape[2] * shape[3]) + " values near 1000");
  }
}

// 16-bit stores convert in the kernels (common.glsl's half_bits), not in the driver: every
// value, through an identity 1x1 conv, must come out as the nearest binary16 with ties to even
// (found here by search over the finite halves, not by the same bit manipulation), infinity from
// 65520 on, and NaN as a NaN: ties and their neighbours in the normal and subnormal ranges, the
// largest finite half, both sides of the smallest normal, overflow, infinities, zero.
TEST_F(OpsTest, HalfStoresRoundToNearestEven) {
  if (!ctx().info().storage_16bit) GTEST_SKIP() << "this device has no 16-bit storage";
  // The convs run through their texel variants only, as the engine's 16-bit tensors do.
  if (ctx().info().max_texel_buffer_elements < 4096)
    GTEST_SKIP() << "this device's texel buffers do not hold the tensors (a device property)";
  auto nearest_half = [](float f) -> uint16_t {
    const uint16_t sign = std::signbit(f) ? 0x8000u : 0u;
    const double a = std::fabs(double(f));
    if (a >= 65520.0) return uint16_t(sign | 0x7c00u);
    uint16_t lo = 0, hi = 0x7bff;  // the last finite half at or below a
    while (lo < hi) {
      const uint16_t mid = uint16_t((lo + hi + 1) / 2);
      if (double(half_to_float(mid)) <= a)
        lo = mid;
      else
        hi = uint16_t(mid - 1);
    }
    const double below = half_to_float(lo), above = half_to_float(uint16_t(lo + 1));
    const bool up = a - below > above - a || (a - below == above - a && (lo & 1u));
    return uint16_t(sign | (up ? lo + 1 : lo));
  };
  std::vector<float> values{0.0f,
                            1.0f,
                            -1.0f,
                            65504.0f,
                            65519.99f,
                            65520.0f,
                            -65520.0f,
                            1e6f,
                            INFINITY,
                            -INFINITY,
                            std::ldexp(1.0f, -14),
                            std::ldexp(1.0f, -24),
                            std::nextafter(std::ldexp(1.0f, -14), 0.0f),
                            std::ldexp(1.0f, -26)};
  for (int k = -24; k <= 15; ++k)  // a tie, and just past and before it, at every exponent
    for (float m : {1.0f + std::ldexp(1.0f, -11), 1.0f + 3 * std::ldexp(1.0f, -11)}) {
      const float tie = std::ldexp(m, k);
      values.insert(values.end(),
                    {tie, std::nextafter(tie, 0.0f), std::nextafter(tie, INFINITY), -tie});
    }
  for (float v : random_floats(400, 78, -70000.f, 70000.f)) values.push_back(v);
  for (float v : random_floats(400, 79, -1e-3f, 1e-3f)) values.push_back(v);
  values.push_back(NAN);
  ConvTiling tiling = default_conv_tiling(ctx().info(), 1, 1, 1, 1, 1);
  DeviceConv identity =
      make_conv(ctx(), {1.0f}, {0.0f}, 1, 1, 1, 1, 1, 0, 0, Activation::kNone, "identity", &tiling);
  // Rows of 64 values are stored as vec4s, rows of 63 value by value.
  for (const int width : {64, 63}) {
    SCOPED_TRACE("rows of " + std::to_string(width));
    std::vector<float> padded = values;
    while (padded.size() % width) padded.push_back(0.5f);
    ref::Tensor x(1, 1, int(padded.size() / width), width);
    x.data = padded;
    DeviceTensor dx = upload(x, "x");
    DeviceTensor out = make_tensor(ctx(), 1, 1, x.h, x.w, "out", rt::MemoryKind::kDevice, true);
    run([&](rt::Sequence& seq) { conv2d(ctx(), seq, identity, {all_of(dx)}, all_of(out)); });
    std::vector<uint16_t> bits(out.elements());
    rt::download(ctx(), out.buffer, bits.data(), bits.size() * sizeof(uint16_t));
    int wrong = 0;
    for (size_t i = 0; i < padded.size(); ++i) {
      const float v = padded[i];
      if (std::isnan(v)) {
        EXPECT_TRUE((bits[i] & 0x7c00u) == 0x7c00u && (bits[i] & 0x3ffu)) << "NaN: " << bits[i];
        continue;
      }
      // 0 + (-0) * 1 is +0: the conv's bias add drops the sign of a negative zero.
      const uint16_t want = v == 0.0f ? 0u : nearest_half(v);
      if (bits[i] != want && ++wrong <= 10)
        ADD_FAILURE() << std::hexfloat << v << ": 0x" << std::hex << bits[i] << ", want 0x" << want;
    }
    EXPECT_EQ(wrong, 0);
  }
}

// Precision::kFp16's encoder kernels: 16-bit inputs (read as texels) and outputs, each op
// against the reference on the same rounded inputs. The output's own rounding adds at most
// 2^-10 |ref| (one ulp: round to nearest or towards zero) to the op's fp32 tolerance.
TEST_F(OpsTest, HalfTensorsMatchReference) {
  if (!ctx().info().storage_16bit) GTEST_SKIP() << "this device has no 16-bit storage";
  // 16-bit tensors are read as texels only (the engine keeps larger ones in fp32).
  if (ctx().info().max_texel_buffer_elements < 64 * 21 * 26)
    GTEST_SKIP() << "this device's texel buffers do not hold the tensors (a device property)";
  const double ulp = std::ldexp(1.0, -10);
  auto expect_half = [&](const DeviceTensor& got, const ref::Tensor& want, Tolerance fp32,
                         const std::string& what) {
    ASSERT_TRUE(got.half) << what;
    expect_close(download(got), want.data, {fp32.atol, fp32.rtol + ulp}, what);
  };
  struct Case {
    const char* name;
    int in_c, out_c, kh, stride, pad;
    bool half_out;
    int width = 26;
    bool winograd = false;  // forced (CPU devices run these shapes direct)
  };
  // The encoders' convs: the 7x7 stem (fp32 image in), 3x3 direct and through Winograd, 3x3
  // stride 2 direct and through Winograd, the 1x1 skip (channel lanes), the 1x1 output conv back
  // to fp32, and convs over rows of whole vec4 texels (VEC4_ROWS: a width that is a multiple of
  // 4): 1x1 and 3x3 at stride 1 and 2.
  for (const Case& c :
       {Case{"stem", 3, 32, 7, 2, 3, true}, Case{"k3", 32, 32, 3, 1, 1, true},
        Case{"winograd", 32, 32, 3, 1, 1, true, 26, true}, Case{"k3_s2", 32, 48, 3, 2, 1, true},
        Case{"k3_s2_winograd", 32, 48, 3, 2, 1, true, 26, true},
        Case{"skip", 32, 48, 1, 2, 0, true}, Case{"output", 48, 64, 1, 1, 0, false},
        Case{"rows_1x1", 32, 48, 1, 1, 0, true, 20}, Case{"rows_1x1_s2", 32, 48, 1, 2, 0, true, 20},
        Case{"rows_3x3", 32, 48, 3, 1, 1, true, 20},
        Case{"rows_3x3_s2", 32, 48, 3, 2, 1, true, 20}}) {
    const bool half_in = c.in_c != 3;
    ref::Tensor x = random_tensor(1, c.in_c, 21, c.width, 71);
    DeviceTensor dx = half_in ? upload_half(x, "x") : upload(x, "x");
    const float bound = std::sqrt(3.f / float(c.in_c * c.kh * c.kh));
    const auto weight = random_floats(size_t(c.out_c) * c.in_c * c.kh * c.kh, 72, -bound, bound);
    const auto bias = random_floats(c.out_c, 73, -0.5f, 0.5f);
    ConvTiling tiling = default_conv_tiling(ctx().info(), c.kh, c.kh, c.stride, c.in_c, c.out_c);
    if (c.winograd) tiling.algorithm = ConvAlgorithm::kWinograd;
    DeviceConv conv = make_conv(ctx(), weight, bias, c.out_c, c.in_c, c.kh, c.kh, c.stride, c.pad,
                                c.pad, Activation::kRelu, c.name, &tiling);
    ref::Tensor want = ref::conv2d({&x}, weight, bias, c.out_c, c.kh, c.kh,
                                   {c.stride, c.pad, c.pad, ref::Activation::kRelu});
    DeviceTensor out =
        make_tensor(ctx(), 1, c.out_c, want.h, want.w, "out", rt::MemoryKind::kDevice, c.half_out);
    run([&](rt::Sequence& seq) { conv2d(ctx(), seq, conv, {all_of(dx)}, all_of(out)); });
    // The conv test's fp32 tolerance.
    if (c.half_out)
      expect_half(out, want, {1e-4, 1e-4}, c.name);
    else
      expect_close(download(out), want.data, {1e-4, 1e-4}, c.name);
  }
  ref::Tensor x = random_tensor(1, 32, 21, 26, 74, -3.f, 5.f);
  DeviceTensor dx = upload_half(x, "x");
  run([&](rt::Sequence& seq) { instance_norm(ctx(), seq, dx, true); });
  expect_half(dx, ref::instance_norm(x, true), {2e-5, 2e-5}, "instance norm");
  ref::Tensor residual = random_tensor(1, 32, 21, 26, 77, -2.f, 2.f);
  DeviceTensor dx2 = upload_half(x, "x2"), dr = upload_half(residual, "residual");
  run([&](rt::Sequence& seq) { instance_norm(ctx(), seq, dx2, true, kInstanceNormEps, &dr); });
  expect_half(dx2, ref::add_relu(residual, ref::instance_norm(x, true)), {2e-5, 2e-5},
              "instance norm + residual");

  ref::Tensor a = random_tensor(1, 32, 21, 26, 75), b = random_tensor(1, 32, 21, 26, 76);
  DeviceTensor da = upload_half(a, "a"), db = upload_half(b, "b");
  DeviceTensor sum = make_tensor(ctx(), 1, 32, 21, 26, "sum", rt::MemoryKind::kDevice, true);
  run([&](rt::Sequence& seq) { add_relu(ctx(), seq, da, db, sum); });
  expect_half(sum, ref::add_relu(a, b), {1e-6, 1e-6}, "add_relu");
}

TEST_F(OpsTest, PointwiseOpsMatchReference) {
  ref::Tensor a = random_tensor(1, 6, 9, 13, 21), b = random_tensor(1, 6, 9, 13, 22);
  ref::Tensor z = random_tensor(1, 6, 9, 13, 23, 0.f, 1.f);
  DeviceTensor da = upload(a, "a"), db = upload(b, "b"), dz = upload(z, "z");
  DeviceTensor sum = make_tensor(ctx(), 1, 6, 9, 13, "sum"),
               prod = make_tensor(ctx(), 1, 6, 9, 13, "p");
  DeviceTensor h = upload(a, "h");
  run([&](rt::Sequence& seq) {
    add_relu(ctx(), seq, da, db, sum);
    multiply(ctx(), seq, {&da, 0}, {&db, 0}, {&prod, 0}, a.size());
    gru_update(ctx(), seq, {&dz, 0}, {&db, 0}, {&h, 0}, a.size());
  });
  // Single roundings of O(1) values: a few ulp.
  expect_close(download(sum), ref::add_relu(a, b).data, {1e-6, 1e-6}, "add_relu");
  expect_close(download(prod), ref::multiply(a, b).data, {1e-6, 1e-6}, "multiply");
  expect_close(download(h), ref::gru_update(a, z, b).data, {1e-6, 1e-6}, "gru_update");
}

TEST_F(OpsTest, ContextSplitMatchesReference) {
  // RAFT-small: 160 context-encoder channels = 96 hidden (tanh) + 64 context (relu).
  ref::Tensor x = random_tensor(1, 160, 16, 20, 31, -4.f, 4.f);
  ref::Tensor hidden, context;
  ref::split_context(x, 96, hidden, context);
  DeviceTensor dx = upload(x, "x");
  DeviceTensor dh = make_tensor(ctx(), 1, 96, 16, 20, "h"),
               dc = make_tensor(ctx(), 1, 64, 16, 20, "c");
  const size_t plane = 16 * 20;
  run([&](rt::Sequence& seq) {
    tanh_of(ctx(), seq, {&dx, 0}, {&dh, 0}, 96 * plane);
    relu_of(ctx(), seq, {&dx, 96 * plane}, {&dc, 0}, 64 * plane);
  });
  // tanh through exp: a few ulp of absolute error on [-1, 1].
  expect_close(download(dh), hidden.data, {1e-6, 0}, "tanh");
  expect_close(download(dc), context.data, {0, 0}, "relu");
}

TEST_F(OpsTest, TanhAndSigmoidStayFiniteForHugeInputs) {
  ref::Tensor x(1, 1, 1, 8);
  x.data = {-1e30f, -100.f, -45.f, -1e-8f, 0.f, 1e-8f, 45.f, 1e30f};
  DeviceTensor dx = upload(x, "x"), dt = make_tensor(ctx(), 1, 1, 1, 8, "t");
  run([&](rt::Sequence& seq) { tanh_of(ctx(), seq, {&dx, 0}, {&dt, 0}, 8); });
  std::vector<float> want;
  for (float v : x.data) want.push_back(std::tanh(v));
  expect_close(download(dt), want, {1e-6, 0}, "tanh extremes");
}

TEST_F(OpsTest, UpdateCoordsMatchesReference) {
  const int h = 7, w = 11;
  ref::Tensor coords(1, 2, h, w);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      coords.at(0, 0, y, x) = float(x) + 0.25f;
      coords.at(0, 1, y, x) = float(y) - 1.5f;
    }
  ref::Tensor delta = random_tensor(1, 2, h, w, 41, -3.f, 3.f);
  DeviceTensor dcoords = upload(coords, "coords"), ddelta = upload(delta, "delta");
  DeviceTensor motion = make_tensor(ctx(), 1, 5, h, w, "motion");  // flow goes to channels 3..4
  ref::Tensor want_coords = coords;
  ref::Tensor want_flow = ref::update_coords(want_coords, delta);
  run([&](rt::Sequence& seq) { update_coords(ctx(), seq, ddelta, dcoords, slice(motion, 3, 2)); });
  expect_close(download(dcoords), want_coords.data, {1e-6, 1e-7}, "coords");
  auto m = download(motion);
  std::vector<float> flow(m.begin() + 3 * h * w, m.end());
  expect_close(flow, want_flow.data, {1e-5, 0}, "flow");  // differences of values ≤ 14
}

// ---- correlation ---------------------------------------------------------------------------

struct Pyramid {
  std::vector<ref::Tensor> ref_levels;
  std::vector<DeviceTensor> dev_levels;
};

TEST_F(OpsTest, CorrelationVolumeAndPyramidMatchReference) {
  const int c = 32, h = 13, w = 17;
  ref::Tensor f1 = random_tensor(1, c, h, w, 51), f2 = random_tensor(1, c, h, w, 52);
  std::vector<ref::Tensor> want{ref::correlation_volume(f1, f2)};
  for (int l = 1; l < 4; ++l) want.push_back(ref::avg_pool2x2(want.back()));

  DeviceTensor d1 = upload(f1, "f1"), d2 = upload(f2, "f2");
  std::vector<DeviceTensor> levels;
  levels.push_back(make_tensor(ctx(), h * w, 1, h, w, "corr0"));
  for (int l = 1; l < 4; ++l)
    levels.push_back(
        make_tensor(ctx(), h * w, 1, levels.back().h / 2, levels.back().w / 2, "corr"));
  run([&](rt::Sequence& seq) {
    correlation_volume(ctx(), seq, d1, d2, levels[0]);
    for (int l = 1; l < 4; ++l) avg_pool2x2(ctx(), seq, levels[l - 1], levels[l]);
  });
  // 32-term dot products of U(-1,1) values: ~1e-6 absolute.
  for (int l = 0; l < 4; ++l)
    expect_close(download(levels[l]), want[l].data, {1e-5, 1e-5}, "level " + std::to_string(l));
}

// The volume from channel blocks, written and pooled in ranges of planes as for a volume
// past the storage binding (here a binding of 16 KiB, forced: 14 ranges of 16 of the 221
// volume rows, 3 of level 1's), then read through texel buffers by the lookup: the same
// values as the reference.
TEST_F(OpsTest, PackedVolumeInRangesMatchesReference) {
  const int c = 32, h = 13, w = 17, radius = 3;
  if (ctx().info().max_texel_buffer_elements < uint64_t(h * w) * (h * w))
    GTEST_SKIP() << "this device's texel buffers do not hold the volume (a device property)";
  ref::Tensor f1 = random_tensor(1, c, h, w, 53), f2 = random_tensor(1, c, h, w, 54);
  std::vector<ref::Tensor> want{ref::correlation_volume(f1, f2)};
  for (int l = 1; l < 4; ++l) want.push_back(ref::avg_pool2x2(want.back()));
  const ref::Tensor coords = random_coords(h, w, 55);
  const auto got = packed_pyramid(f1, f2, coords, radius, false);
  // 32-term dot products of U(-1,1) values (~1e-6), as the storage-buffer volume.
  for (int l = 0; l < 4; ++l)
    expect_close(got[l], want[l].data, {1e-5, 1e-5}, "level " + std::to_string(l));
  expect_close(got[4], ref::corr_lookup(want, coords, radius).data, {1e-5, 1e-5},
               "texel volume lookup");
}

// The packed product under every kind of tiling: shuffled rows or not, tiles smaller and
// larger than a range of rows (a 16 KiB binding: 16 rows of level 0), rows per lane that do not
// divide the tile (12 rows over 8 lanes: clamped), a pooled second map (level 1), fp32 and
// fp16, planes of whole vec4s or not (13 x 17: level 0 not, level 1 of 6 x 8 so; 13 x 20: both,
// each ending in half a lane's 8 columns); compared with the reference volume.
TEST_F(OpsTest, PackedVolumeTilingsMatchReference) {
  for (const int w : {17, 20}) {
    SCOPED_TRACE("13 x " + std::to_string(w));
    packed_tilings_match_reference(13, w);
  }
}

void OpsTest::packed_tilings_match_reference(int h, int w) {
  const int c = 32;
  if (ctx().info().max_texel_buffer_elements < uint64_t(h * w) * (h * w))
    GTEST_SKIP() << "this device's texel buffers do not hold the volume (a device property)";
  ref::Tensor f1 = random_tensor(1, c, h, w, 59), f2 = random_tensor(1, c, h, w, 60);
  const ref::Tensor pooled2 = ref::avg_pool2x2(f2);
  const std::vector<ref::Tensor> want{ref::correlation_volume(f1, f2),
                                      ref::avg_pool2x2(ref::correlation_volume(f1, f2))};
  DeviceTensor d1 = upload(f1, "f1"), b1 = make_tensor(ctx(), 1, c, h, w, "b1");
  std::vector<DeviceTensor> maps, blocks;
  maps.push_back(upload(f2, "f2"));
  maps.push_back(upload(pooled2, "f2 pooled"));
  for (const DeviceTensor& m : maps) blocks.push_back(make_tensor(ctx(), 1, c, m.h, m.w, "b2"));
  run([&](rt::Sequence& seq) {
    pack_channel_blocks(ctx(), seq, d1, b1);
    for (size_t l = 0; l < maps.size(); ++l) pack_channel_blocks(ctx(), seq, maps[l], blocks[l]);
  });
  const CorrTiling tilings[] = {{8, 8, 16, false}, {40, 8, 16, true}, {40, 8, 16, false},
                                {16, 4, 8, true},  {12, 6, 16, true}, {4, 8, 24, true}};
  const bool half_too = ctx().info().storage_16bit;
  int shuffled = 0;
  for (const CorrTiling& t : tilings) {
    const std::string name = std::to_string(t.rows) + "x" + std::to_string(t.columns) + " wg " +
                             std::to_string(t.workgroup) + (t.shuffle_rows ? " shuffled" : "");
    if (shuffles_rows(ctx().info(), t)) ++shuffled;
    for (bool half : {false, true}) {
      if (half && !half_too) continue;
      for (size_t l = 0; l < maps.size(); ++l) {
        DeviceTensor corr = make_tensor(ctx(), h * w, 1, maps[l].h, maps[l].w, "corr",
                                        rt::MemoryKind::kDevice, half);
        run([&](rt::Sequence& seq) {
          correlation_volume(ctx(), seq, b1, blocks[l], corr, true, 16 << 10, &t);
        });
        // fp32: 32-term dot products of U(-1,1) values (~1e-6); fp16: also one rounding of
        // at most 2^-10 relative.
        expect_close(download(corr), want[l].data, {1e-5, half ? std::ldexp(1.0, -10) : 1e-5},
                     name + (half ? " half" : "") + " level " + std::to_string(l));
      }
    }
  }
  if (ctx().info().is_cpu && ctx().info().subgroup_shuffle) {
    EXPECT_GT(shuffled, 0);
  }
}

// Precision::kFp16: the same pyramid stored as 16-bit floats, written in ranges. Every level
// is computed in fp32 and rounded once, with a relative error of at most 2^-10 (one fp16 ulp:
// Vulkan rounds to nearest or towards zero), so level l may be off by 2^-10 * |v_l|, and a
// lookup, a convex combination of taps, by 2^-10 times the same lookup of |v|; plus the fp32
// test's 1e-5.
TEST_F(OpsTest, HalfVolumeInRangesMatchesReference) {
  const int c = 32, h = 13, w = 17, radius = 3;
  if (!ctx().info().storage_16bit) GTEST_SKIP() << "this device has no 16-bit storage";
  if (ctx().info().max_texel_buffer_elements < uint64_t(h * w) * (h * w))
    GTEST_SKIP() << "this device's texel buffers do not hold the volume (a device property)";
  ref::Tensor f1 = random_tensor(1, c, h, w, 56), f2 = random_tensor(1, c, h, w, 57);
  std::vector<ref::Tensor> want{ref::correlation_volume(f1, f2)};
  for (int l = 1; l < 4; ++l) want.push_back(ref::avg_pool2x2(want.back()));
  std::vector<ref::Tensor> bound = want;
  for (ref::Tensor& level : bound)
    for (float& v : level.data) v = std::abs(v);
  const ref::Tensor coords = random_coords(h, w, 58);
  const ref::Tensor want_lookup = ref::corr_lookup(want, coords, radius);
  const ref::Tensor bound_lookup = ref::corr_lookup(bound, coords, radius);
  const auto half = packed_pyramid(f1, f2, coords, radius, true);
  const double ulp = std::ldexp(1.0, -10);
  auto expect_within = [&](const std::vector<float>& got, const ref::Tensor& ref,
                           const ref::Tensor& magnitude, const std::string& what, bool stored) {
    ASSERT_EQ(got.size(), ref.data.size()) << what;
    size_t bad = 0, rounded = 0;
    for (size_t i = 0; i < got.size(); ++i) {
      const double err = std::abs(double(got[i]) - double(ref.data[i]));
      if (!(err <= 1e-5 + ulp * magnitude.data[i])) ++bad;
      if (err > std::ldexp(magnitude.data[i], -16)) ++rounded;
    }
    EXPECT_EQ(bad, 0u) << what << ": " << bad << " of " << got.size() << " values out of bound";
    // A stored level is really 16-bit: most of its values differ from the fp32 reference by
    // more than 2^-16 of their size (fp16 rounding moves 97 % of them that far, fp32 sums of
    // 32 terms none).
    if (stored) {
      EXPECT_GT(rounded, got.size() / 2) << what;
    }
  };
  for (int l = 0; l < 4; ++l)
    expect_within(half[l], want[l], bound[l], "half level " + std::to_string(l), true);
  expect_within(half[4], want_lookup, bound_lookup, "half volume lookup", false);
}

TEST_F(OpsTest, HalfVolumeNeedsTexelReads) {
  if (!ctx().info().storage_16bit) GTEST_SKIP() << "this device has no 16-bit storage";
  DeviceTensor f = make_tensor(ctx(), 1, 4, 4, 4, "f");
  DeviceTensor half = make_tensor(ctx(), 16, 1, 4, 4, "corr0", rt::MemoryKind::kDevice, true);
  DeviceTensor full = make_tensor(ctx(), 16, 1, 2, 2, "corr1");
  rt::Sequence seq(ctx());
  seq.begin();
  const auto message = [](const auto& record) {
    try {
      record();
    } catch (const std::exception& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(
      message([&] { correlation_volume(ctx(), seq, f, f, half, false); }).find("channel blocks"),
      std::string::npos);
  EXPECT_NE(message([&] { avg_pool2x2(ctx(), seq, half, full); }).find("same precision"),
            std::string::npos);
}

class LookupTest : public OpsTest, public ::testing::WithParamInterface<int> {};

TEST_P(LookupTest, VolumeAndOnTheFlyMatchReference) {
  const int radius = GetParam();
  const int c = 24, h = 19, w = 23;  // levels 19×23, 9×11, 4×5, 2×2
  ref::Tensor f1 = random_tensor(1, c, h, w, 61), f2 = random_tensor(1, c, h, w, 62);
  std::vector<ref::Tensor> volume{ref::correlation_volume(f1, f2)};
  std::vector<ref::Tensor> fmap2{f2};
  for (int l = 1; l < 4; ++l) {
    volume.push_back(ref::avg_pool2x2(volume.back()));
    fmap2.push_back(ref::avg_pool2x2(fmap2.back()));
  }
  // coords1 = grid + flow: integer, fractional, and far outside the image.
  ref::Tensor coords(1, 2, h, w);
  std::mt19937 rng(63);
  std::uniform_real_distribution<float> flow(-6.f, 6.f);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const int kind = (y * w + x) % 4;
      float u = kind == 0 ? std::round(flow(rng)) : flow(rng);
      float v = kind == 0 ? std::round(flow(rng)) : flow(rng);
      if (kind == 3) u += (x % 2 ? 40.f : -40.f);
      coords.at(0, 0, y, x) = float(x) + u;
      coords.at(0, 1, y, x) = float(y) + v;
    }
  ref::Tensor want = ref::corr_lookup(volume, coords, radius);

  DeviceTensor dcoords = upload(coords, "coords"), d1 = upload(f1, "f1");
  std::vector<DeviceTensor> dvol, dfm;
  for (int l = 0; l < 4; ++l) {
    dvol.push_back(upload(volume[l], "vol"));
    dfm.push_back(upload(fmap2[l], "fm2"));
  }
  const int side = 2 * radius + 1;
  DeviceTensor out_vol = make_tensor(ctx(), 1, 4 * side * side, h, w, "lookup_volume");
  DeviceTensor out_otf = make_tensor(ctx(), 1, 4 * side * side + 3, h, w, "lookup_otf");
  run([&](rt::Sequence& seq) {
    corr_lookup_volume(ctx(), seq, {&dvol[0], &dvol[1], &dvol[2], &dvol[3]}, dcoords, radius,
                       all_of(out_vol));
    corr_lookup_on_the_fly(ctx(), seq, d1, {&dfm[0], &dfm[1], &dfm[2], &dfm[3]}, dcoords, radius,
                           slice(out_otf, 0, 4 * side * side));
  });
  // Bilinear weights of O(1) correlation values: a few ulp from the volume; on the fly adds a
  // 24-term dot product per tap (~1e-6).
  auto vol = download(out_vol);
  expect_close(vol, want.data, {2e-6, 2e-6}, "volume lookup");
  auto otf = download(out_otf);
  otf.resize(vol.size());
  expect_close(otf, want.data, {1e-5, 1e-5}, "on-the-fly lookup vs reference");
  expect_close(otf, vol, {1e-5, 1e-5}, "on-the-fly vs volume");

  // The same from channel blocks (4 channels per texel), as the correlation block runs it,
  // where the device's texel buffers hold them (a device property, not a failure).
  if (ctx().info().max_texel_buffer_elements < d1.elements()) return;
  auto blocks = [&](const DeviceTensor& t) {
    return make_tensor(ctx(), t.n, (t.c + 3) / 4 * 4, t.h, t.w, "blocks");
  };
  DeviceTensor b1 = blocks(d1);
  std::vector<DeviceTensor> bfm;
  for (int l = 0; l < 4; ++l) bfm.push_back(blocks(dfm[l]));
  DeviceTensor out_packed = make_tensor(ctx(), 1, 4 * side * side, h, w, "lookup_packed");
  run([&](rt::Sequence& seq) {
    pack_channel_blocks(ctx(), seq, d1, b1);
    for (int l = 0; l < 4; ++l) pack_channel_blocks(ctx(), seq, dfm[l], bfm[l]);
    corr_lookup_on_the_fly(ctx(), seq, b1, {&bfm[0], &bfm[1], &bfm[2], &bfm[3]}, dcoords, radius,
                           all_of(out_packed), true);
  });
  expect_close(download(out_packed), want.data, {1e-5, 1e-5}, "packed on-the-fly lookup");
}

// Channel blocks of a tensor whose channel count is not a multiple of 4: every value in its
// block and lane, zeros in the padding lanes.
TEST_F(OpsTest, ChannelBlocksPackEveryValue) {
  const int n = 2, c = 6, h = 3, w = 5;
  ref::Tensor x = random_tensor(n, c, h, w, 401);
  DeviceTensor dx = upload(x, "x");
  DeviceTensor packed = make_tensor(ctx(), n, 8, h, w, "packed");
  run([&](rt::Sequence& seq) { pack_channel_blocks(ctx(), seq, dx, packed); });
  const auto got = download(packed);
  for (int b = 0; b < n; ++b)
    for (int ch = 0; ch < 8; ++ch)
      for (int y = 0; y < h; ++y)
        for (int xx = 0; xx < w; ++xx) {
          const size_t at = (((size_t(b) * 2 + ch / 4) * h + y) * w + xx) * 4 + ch % 4;
          EXPECT_EQ(got[at], ch < c ? x.at(b, ch, y, xx) : 0.f) << b << " " << ch;
        }
}

INSTANTIATE_TEST_SUITE_P(Radii, LookupTest, ::testing::Values(3, 4));

// ---- upsampling and input ------------------------------------------------------------------

TEST_F(OpsTest, ConvexUpsampleMatchesReference) {
  const int h = 5, w = 7;
  ref::Tensor flow = random_tensor(1, 2, h, w, 71, -4.f, 4.f);
  ref::Tensor mask = random_tensor(1, 576, h, w, 72, -3.f, 3.f);
  ref::Tensor want = ref::convex_upsample(flow, mask);
  DeviceTensor df = upload(flow, "flow"), dm = upload(mask, "mask");
  DeviceTensor out = make_tensor(ctx(), 1, 2, 8 * h, 8 * w, "up");
  run([&](rt::Sequence& seq) { convex_upsample(ctx(), seq, df, dm, out); });
  // Softmax-weighted sums of values ≤ 32: ~1e-5 absolute.
  expect_close(download(out), want.data, {3e-5, 1e-5}, "convex");
}

TEST_F(OpsTest, BilinearUpsampleMatchesReference) {
  for (auto [h, w] : {std::pair{5, 7}, std::pair{16, 20}}) {
    ref::Tensor flow = random_tensor(1, 2, h, w, 81, -4.f, 4.f);
    ref::Tensor want = ref::bilinear_upsample8(flow);
    DeviceTensor df = upload(flow, "flow"), out = make_tensor(ctx(), 1, 2, 8 * h, 8 * w, "up");
    run([&](rt::Sequence& seq) { bilinear_upsample8(ctx(), seq, df, out); });
    // torch and the shader compute the source index in float, the reference in double: the
    // index (≤ 20) differs by up to 2 ulp ≈ 4e-6, and neighbouring values of 8·flow differ by
    // up to 64, so 2.6e-4 px can separate them.
    expect_close(download(out), want.data, {2.6e-4, 0}, "bilinear");
  }
}

// The mask is 0/1, so the shader and the twin must agree exactly, except on pixels whose two
// sides of the threshold differ by less than float rounding (the shader may fuse
// multiply-adds): those are counted and must be rare.
TEST_F(OpsTest, ConsistencyMaskMatchesReference) {
  const int padded_h = 24, padded_w = 40;
  const Pad pad{1, 2, 3, 0};  // crop 21 × 37
  const int h = padded_h - pad.top - pad.bottom, w = padded_w - pad.left - pad.right;
  // A smooth forward flow and backward ≈ -forward plus noise: consistent and inconsistent
  // pixels both occur.
  ref::Tensor forward(1, 2, padded_h, padded_w);
  for (int y = 0; y < padded_h; ++y)
    for (int x = 0; x < padded_w; ++x) {
      forward.at(0, 0, y, x) = 4.f * std::sin(0.2f * float(x) + 0.1f * float(y)) + 1.f;
      forward.at(0, 1, y, x) = 3.f * std::cos(0.15f * float(y) - 0.05f * float(x));
    }
  ref::Tensor noise = random_tensor(1, 2, padded_h, padded_w, 72, -1.5f, 1.5f);
  ref::Tensor backward(1, 2, padded_h, padded_w);
  for (size_t i = 0; i < backward.data.size(); ++i)
    backward.data[i] = -forward.data[i] + noise.data[i];
  const float alpha = 0.01f, beta = 0.5f;
  std::vector<double> margin;
  const ref::Tensor want =
      ref::consistency_mask(forward, backward, pad.top, pad.left, h, w, alpha, beta, &margin);
  DeviceTensor df = upload(forward, "forward"), db = upload(backward, "backward");
  DeviceTensor dm = make_tensor(ctx(), 1, 1, h, w, "mask");
  run([&](rt::Sequence& seq) { consistency_mask(ctx(), seq, df, db, pad, alpha, beta, dm); });
  const std::vector<float> got = download(dm);
  ASSERT_EQ(got.size(), want.data.size());
  size_t consistent = 0, outside = 0, disagree = 0, on_threshold = 0;
  for (size_t i = 0; i < got.size(); ++i) {
    consistent += want.data[i] == 1.f;
    const int y = int(i) / w, x = int(i) % w;
    const float qx = float(x) + forward.at(0, 0, pad.top + y, pad.left + x);
    const float qy = float(y) + forward.at(0, 1, pad.top + y, pad.left + x);
    outside += !(qx >= 0.f && qx <= float(w - 1) && qy >= 0.f && qy <= float(h - 1));
    if (got[i] == want.data[i]) continue;
    if (std::abs(margin[i]) < 1e-4) {
      ++on_threshold;
    } else {
      ++disagree;
    }
  }
  EXPECT_EQ(disagree, 0u) << "mask pixels that differ from the reference off the threshold";
  EXPECT_LE(on_threshold, 2u);
  // The data exercises every branch: consistent, inconsistent inside, and leaving the image.
  EXPECT_GT(consistent, got.size() / 10);
  EXPECT_LT(consistent + outside, got.size() * 9 / 10);
  EXPECT_GT(outside, 10u);
}

// Hand-computed: rows 0-1 move right by 0.25 px and row 2 left by 0.25 px, each with the exact
// inverse as backward flow, so every pixel is consistent except those whose p + f(p) leaves
// the image (the last column of rows 0-1, the first of row 2), where the clamped taps would
// otherwise find a matching backward flow.
TEST_F(OpsTest, ConsistencyMaskMarksPixelsLeavingTheImage) {
  const int h = 3, w = 6;
  ref::Tensor forward(1, 2, h, w), backward(1, 2, h, w);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      forward.at(0, 0, y, x) = y < 2 ? 0.25f : -0.25f;
      backward.at(0, 0, y, x) = -forward.at(0, 0, y, x);
    }
  DeviceTensor df = upload(forward, "forward"), db = upload(backward, "backward");
  DeviceTensor dm = make_tensor(ctx(), 1, 1, h, w, "mask");
  run([&](rt::Sequence& seq) { consistency_mask(ctx(), seq, df, db, Pad{}, 0.01f, 0.5f, dm); });
  const std::vector<float> got = download(dm);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const bool leaves = y < 2 ? x == w - 1 : x == 0;
      EXPECT_EQ(got[size_t(y) * w + x], leaves ? 0.f : 1.f) << x << "," << y;
    }
}

TEST_F(OpsTest, PrepareImagePadsAndNormalises) {
  const int h = 13, w = 19;
  const size_t stride = w * 3 + 5;  // rows padded with junk bytes
  std::vector<uint8_t> rgb(stride * h, 0xAB);
  std::mt19937 rng(91);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w * 3; ++x) rgb[y * stride + x] = static_cast<uint8_t>(rng() & 0xff);
  Pad pad{2, 1, 3, 0};
  ref::Tensor want =
      ref::prepare_image(rgb.data(), h, w, stride, pad.top, pad.bottom, pad.left, pad.right);
  std::vector<uint8_t> padded(rgb);
  padded.resize((padded.size() + 3) / 4 * 4);
  rt::Buffer bytes = ctx().allocator().create(padded.size(), rt::MemoryKind::kDevice, "rgb");
  rt::upload(ctx(), bytes, padded.data(), padded.size());
  DeviceTensor out = make_tensor(ctx(), 2, 3, want.h, want.w, "prepared");
  // BGR input: the same pixels with R and B swapped must give the same tensor.
  std::vector<uint8_t> bgr(padded);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) std::swap(bgr[y * stride + x * 3], bgr[y * stride + x * 3 + 2]);
  rt::Buffer bgr_bytes = ctx().allocator().create(bgr.size(), rt::MemoryKind::kDevice, "bgr");
  rt::upload(ctx(), bgr_bytes, bgr.data(), bgr.size());
  run([&](rt::Sequence& seq) {
    prepare_image(ctx(), seq,
                  {&bytes, uint32_t(h), uint32_t(w), uint32_t(stride), 0, PixelFormat::kRgb8}, pad,
                  out, 0);
    prepare_image(ctx(), seq,
                  {&bgr_bytes, uint32_t(h), uint32_t(w), uint32_t(stride), 0, PixelFormat::kBgr8},
                  pad, out, 1);
  });
  auto got = download(out);
  const size_t one = want.size();
  // The same float expression as torch's 2*(x/255)-1; the driver may divide through a
  // reciprocal, which costs up to 2 ulp of values ≤ 1 (2.4e-7).
  expect_close(std::vector<float>(got.begin(), got.begin() + one), want.data, {2.4e-7, 0}, "rgb");
  expect_close(std::vector<float>(got.begin() + one, got.end()), want.data, {2.4e-7, 0}, "bgr");
}

}  // namespace
}  // namespace vkflow::raft

namespace vkflow::raft {
namespace {

// Jobs of more than 65535 workgroups go out as 2-D grids; these shapes take that path.
TEST_F(OpsTest, LargeFlatJobsCoverEveryElement) {
  ref::Tensor a = random_tensor(2, 64, 240, 320, 101), b = random_tensor(2, 64, 240, 320, 102);
  DeviceTensor da = upload(a, "a"), db = upload(b, "b"),
               out = make_tensor(ctx(), 2, 64, 240, 320, "o");
  run([&](rt::Sequence& seq) { add_relu(ctx(), seq, da, db, out); });
  expect_close(download(out), ref::add_relu(a, b).data, {1e-6, 1e-6}, "add_relu 9.8M");

  ref::Tensor planes = random_tensor(4800, 1, 60, 80, 103);
  ref::Tensor want = ref::avg_pool2x2(planes);
  DeviceTensor dp = upload(planes, "planes"),
               pooled = make_tensor(ctx(), 4800, 1, 30, 40, "pooled");
  run([&](rt::Sequence& seq) { avg_pool2x2(ctx(), seq, dp, pooled); });
  expect_close(download(pooled), want.data, {1e-6, 1e-6}, "avg_pool 5.8M");
}

// avg_pool2x2 through each of its paths: rows of 8k values (vec4 loads, one vec4 store per 4
// outputs), of 4k + 2 (vec4 loads, scalar stores), odd rows and heights (one output per
// invocation), each with the output written in ranges of a 4 KiB binding (several ranges,
// the first plane of each range passed to the kernel) and whole.
TEST_F(OpsTest, AvgPoolEveryRowPathMatchesReference) {
  struct Shape {
    int planes, h, w;
  };
  for (const Shape& s : {Shape{140, 9, 24}, Shape{140, 8, 12}, Shape{140, 7, 17}}) {
    const std::string what = std::to_string(s.h) + "x" + std::to_string(s.w);
    const ref::Tensor planes = random_tensor(s.planes, 1, s.h, s.w, 104 + s.w);
    const ref::Tensor want = ref::avg_pool2x2(planes);
    const DeviceTensor in = upload(planes, "planes");
    DeviceTensor whole = make_tensor(ctx(), s.planes, 1, s.h / 2, s.w / 2, "whole"),
                 ranged = make_tensor(ctx(), s.planes, 1, s.h / 2, s.w / 2, "ranged",
                                      rt::MemoryKind::kDeviceRanged);
    ASSERT_GT(ranged.elements() * sizeof(float), 2u * (4 << 10)) << what;
    // Ranges of the output need the input in a texel view (a storage input is one binding).
    const bool texels = ctx().info().max_texel_buffer_elements >= planes.data.size();
    run([&](rt::Sequence& seq) {
      avg_pool2x2(ctx(), seq, in, whole);
      if (texels) avg_pool2x2(ctx(), seq, in, ranged, 4 << 10);
    });
    // Sums of four U(-1,1) values in fp32 against the reference's double sum: within an ulp.
    expect_close(download(whole), want.data, {1e-6, 1e-6}, "avg_pool " + what);
    if (texels)
      expect_close(download(ranged), want.data, {1e-6, 1e-6}, "avg_pool in ranges " + what);
  }
}

TEST_F(OpsTest, CorrelationAtMiddleburySize) {
  // 640×480 → a 60×80 grid: 4800 planes, a 92 MB level 0.
  const int c = 16, h = 60, w = 80;
  ref::Tensor f1 = random_tensor(1, c, h, w, 111), f2 = random_tensor(1, c, h, w, 112);
  ref::Tensor want = ref::correlation_volume(f1, f2);
  DeviceTensor d1 = upload(f1, "f1"), d2 = upload(f2, "f2");
  DeviceTensor vol = make_tensor(ctx(), h * w, 1, h, w, "corr0");
  run([&](rt::Sequence& seq) { correlation_volume(ctx(), seq, d1, d2, vol); });
  expect_close(download(vol), want.data, {1e-5, 1e-5}, "volume 4800x4800");
}

}  // namespace
}  // namespace vkflow::raft

namespace vkflow::raft {
namespace {

// Every kernel variant (storage or texel loads, lanes over pixels or over channels, 1 to 4
// blocks of output channels per invocation, the blocks padded past out_c) on the same
// concatenated-input 3×3 and strided 1×1 convs, whatever the device's default.
TEST_F(OpsTest, EveryConvVariantMatchesReference) {
  const ConvTiling variants[] = {{16, 1, 64, false, false}, {16, 1, 64, true, false},
                                 {8, 1, 24, true, false},   {16, 1, 8, true, true},
                                 {8, 1, 16, true, true},    {16, 2, 64, true, false},
                                 {8, 4, 24, true, false},   {16, 3, 64, false, false},
                                 {8, 2, 16, true, false},   {32, 1, 64, true, false}};
  struct Shape {
    int n, h, w, in_a, in_b, out_c, k, stride, pad;
  };
  // 3x3; 1x1 at stride 2; 1x1 on whole vec4 rows (VEC4_ROWS); 7x7 at stride 2 (the stem's);
  // 3x3 at strides 1 and 2 and 7x7 at stride 2 on whole vec4 rows.
  const Shape shapes[] = {{1, 13, 29, 7, 5, 37, 3, 1, 1}, {2, 17, 31, 6, 3, 40, 1, 2, 0},
                          {1, 9, 24, 10, 6, 12, 1, 1, 0}, {1, 20, 37, 2, 1, 9, 7, 2, 3},
                          {1, 13, 28, 7, 5, 37, 3, 1, 1}, {2, 17, 32, 6, 3, 21, 3, 2, 1},
                          {1, 20, 36, 2, 1, 9, 7, 2, 3}};
  for (const auto& s : shapes) {
    ref::Tensor a = random_tensor(s.n, s.in_a, s.h, s.w, 201),
                b = random_tensor(s.n, s.in_b, s.h, s.w, 202);
    const int in_c = s.in_a + s.in_b;
    const float bound = std::sqrt(3.f / float(in_c * s.k * s.k));
    auto weight = random_floats(size_t(s.out_c) * in_c * s.k * s.k, 203, -bound, bound);
    auto bias = random_floats(s.out_c, 204);
    ref::Tensor want = ref::conv2d({&a, &b}, weight, bias, s.out_c, s.k, s.k,
                                   {s.stride, s.pad, s.pad, ref::Activation::kRelu});
    DeviceTensor da = upload(a, "a"), db = upload(b, "b");
    for (const auto& t : variants) {
      // Texel variants where the device's texel buffers hold the tensors (a device property).
      if (t.texel_loads && ctx().info().max_texel_buffer_elements < weight.size()) continue;
      DeviceConv conv = make_conv(ctx(), weight, bias, s.out_c, in_c, s.k, s.k, s.stride, s.pad,
                                  s.pad, Activation::kRelu, "variant", &t);
      DeviceTensor out = make_tensor(ctx(), want.n, want.c, want.h, want.w, "out");
      run([&](rt::Sequence& seq) {
        conv2d(ctx(), seq, conv, {all_of(da), all_of(db)}, all_of(out));
      });
      // Sums of ≤ 147 products of O(1) values: 1e-5 covers fp32 rounding.
      expect_close(download(out), want.data, {1e-5, 1e-5},
                   std::string(t.texel_loads ? "texel" : "storage") +
                       (t.oc_lanes ? " channel-lanes" : " pixel-lanes") + " wg" +
                       std::to_string(t.workgroup) + " oc_vecs " + std::to_string(t.oc_vecs) +
                       " k" + std::to_string(s.k) + " s" + std::to_string(s.stride));
    }
  }
}

// Winograd for each kernel it computes (3x3, 1x5, 5x1) in every configuration: storage or
// texel loads, other GEMM tilings, and a scratch so small that the tiles run in chunks of 5
// (the last one partial, one chunk spanning both images), at an odd size (partial tiles), 3
// inputs, channel counts that are not multiples of 4, into a channel range of the output.
TEST_F(OpsTest, WinogradMatchesReference) {
  const int n = 2, h = 13, w = 29, out_c = 37, out_offset = 3, out_total = 45;
  const int in_channels[] = {7, 5, 2};
  const int in_c = 14;
  std::vector<ref::Tensor> x;
  for (int i = 0; i < 3; ++i) x.push_back(random_tensor(n, in_channels[i], h, w, 301 + i));
  DeviceTensor d0 = upload(x[0], "x0"), d1 = upload(x[1], "x1"), d2 = upload(x[2], "x2");
  struct Kernel {
    int kh, kw, positions;
  };
  for (const Kernel k : {Kernel{3, 3, 36}, Kernel{1, 5, 8}, Kernel{5, 1, 8}}) {
    const std::string shape = std::to_string(k.kh) + "x" + std::to_string(k.kw) + " ";
    const float bound = std::sqrt(3.f / float(in_c * k.kh * k.kw));
    auto weight = random_floats(size_t(out_c) * in_c * k.kh * k.kw, 305, -bound, bound);
    auto bias = random_floats(out_c, 306);
    ref::Tensor want = ref::conv2d({&x[0], &x[1], &x[2]}, weight, bias, out_c, k.kh, k.kw,
                                   {1, k.kh / 2, k.kw / 2, ref::Activation::kTanh});
    ConvTiling base = default_conv_tiling(ctx().info(), k.kh, k.kw, 1, in_c, out_c);
    base.algorithm = ConvAlgorithm::kWinograd;
    struct Variant {
      const char* name;
      bool texel;
      uint32_t tiles, oc_vecs, workgroup;
      uint64_t scratch_tiles;  // 0: the default scratch size
      bool every_kernel;       // false: 3x3 only (each variant compiles its own pipelines)
      bool shuffle = true;     // ConvTiling::shuffle_weights (used where shuffles_weights allows)
    };
    // With 8-lane subgroups (lavapipe), the texel variants shuffle their weights: 8x8 (the CPU
    // default; 37 outputs pad to 16 blocks) four vec4s per lane, 4x4 two, 8x2 (two subgroups
    // per workgroup) and 3x2 one, 4x1 one for the first 4 lanes (the others load a clamped copy).
    const Variant variants[] = {{"texel", true, 8, 2, 16, 0, true},
                                {"storage", false, 8, 2, 16, 0, false},
                                {"texel 4x4 wg8", true, 4, 4, 8, 0, true},
                                {"texel 8x8 wg8", true, 8, 8, 8, 0, true},
                                {"texel 4x4 wg8 unshuffled", true, 4, 4, 8, 0, false, false},
                                {"texel 4x1 wg8", true, 4, 1, 8, 0, false},
                                {"storage chunks of 5", false, 8, 2, 16, 5, true},
                                {"texel chunks of 5", true, 3, 2, 8, 5, false}};
    int shuffled = 0;
    for (const auto& v : variants) {
      if (!v.every_kernel && k.kh != 3) continue;
      ConvTiling t = base;
      t.texel_loads = v.texel;
      t.gemm_tiles = v.tiles;
      t.gemm_oc_vecs = v.oc_vecs;
      t.gemm_workgroup = v.workgroup;
      t.shuffle_weights = v.shuffle;
      if (shuffles_weights(ctx().info(), t)) ++shuffled;
      // One tile of the widest stage: positions x 10 blocks of 4 output channels x 16 bytes.
      if (v.scratch_tiles) t.scratch_bytes = v.scratch_tiles * k.positions * 10 * 16;
      DeviceConv conv = make_conv(ctx(), weight, bias, out_c, in_c, k.kh, k.kw, 1, k.kh / 2,
                                  k.kw / 2, Activation::kTanh, v.name, &t);
      DeviceTensor out = make_tensor(ctx(), n, out_total, want.h, want.w, "out");
      std::vector<float> sentinel(out.elements(), 7.f);
      rt::upload(ctx(), out.buffer, sentinel.data(), sentinel.size() * sizeof(float));
      run([&](rt::Sequence& seq) {
        conv2d(ctx(), seq, conv, {all_of(d0), all_of(d1), all_of(d2)},
               slice(out, out_offset, out_c));
      });
      const auto got = download(out);
      std::vector<float> in_range, untouched;
      for (int b = 0; b < n; ++b)
        for (int c = 0; c < out_total; ++c) {
          auto first = got.begin() + (size_t(b) * out_total + c) * out.plane();
          auto& dst = (c >= out_offset && c < out_offset + out_c) ? in_range : untouched;
          dst.insert(dst.end(), first, first + out.plane());
        }
      // The transforms scale values by up to 5.25 (input) and 8 (output) on 70- to 126-term
      // sums of O(1) values: measured 5.9e-6 (3x3), 1.9e-6 (1x5), 1.5e-6 (5x1); 1e-5 still
      // catches a wrong tap or tile (O(0.1)).
      expect_close(in_range, want.data, {1e-5, 1e-5}, shape + v.name);
      EXPECT_EQ(untouched, std::vector<float>(untouched.size(), 7.f)) << shape << v.name;
    }
    // Both ways ran where the device shuffles (the "unshuffled" variant forces loads).
    if (ctx().info().is_cpu && ctx().info().subgroup_shuffle) {
      EXPECT_GT(shuffled, 0) << shape;
    }
  }
}

// Every kernel a kept Winograd input serves (3x3, 1x5, 5x1), with texel and storage loads.
struct WinogradCase {
  int kh, kw;
  bool texel;
  std::string name;
};
std::vector<WinogradCase> winograd_cases() {
  std::vector<WinogradCase> cases;
  for (const auto& [kh, kw] : {std::pair{3, 3}, std::pair{1, 5}, std::pair{5, 1}})
    for (const bool texel : {true, false})
      cases.push_back(
          {kh, kw, texel,
           std::to_string(kh) + "x" + std::to_string(kw) + (texel ? " texel" : " storage")});
  return cases;
}

// A kept Winograd input shared by two convs, as the GRU uses it: V's blocks [a | b | c], with b
// 6 channels (so its last block is half zeros); conv 1 reads [a, b] with its own weights, conv 2
// reads [b, c] with weights rearranged to V's order (zeros at the gap). Each matches the
// reference conv of the plain concatenation, for every kernel shape, texel and storage loads.
TEST_F(OpsTest, KeptWinogradInputMatchesReference) {
  const int h = 11, w = 21, out_c = 10;
  const ref::Tensor a = random_tensor(1, 8, h, w, 401), b = random_tensor(1, 6, h, w, 402),
                    c = random_tensor(1, 8, h, w, 403);
  DeviceTensor da = upload(a, "a"), db = upload(b, "b"), dc = upload(c, "c");
  for (const WinogradCase& k : winograd_cases()) {
    const bool texel = k.texel;
    const std::string& what = k.name;
    const int taps = k.kh * k.kw;
    const float bound = std::sqrt(3.f / float(14 * taps));
    auto w1 = random_floats(size_t(out_c) * 14 * taps, 404, -bound, bound);
    auto w2 = random_floats(size_t(out_c) * 14 * taps, 405, -bound, bound);
    auto bias1 = random_floats(out_c, 406), bias2 = random_floats(out_c, 407);
    const ref::Conv2dParams params{1, k.kh / 2, k.kw / 2, ref::Activation::kNone};
    const ref::Tensor want1 = ref::conv2d({&a, &b}, w1, bias1, out_c, k.kh, k.kw, params);
    const ref::Tensor want2 = ref::conv2d({&b, &c}, w2, bias2, out_c, k.kh, k.kw, params);
    // w2 in V's order: b's 6 channels, 2 zeros, c's 8.
    std::vector<float> w2_kept(size_t(out_c) * 16 * taps, 0.f);
    for (int o = 0; o < out_c; ++o)
      for (int j = 0; j < 16; ++j) {
        const int from = j < 6 ? j : j < 8 ? -1 : j - 2;
        if (from >= 0)
          std::copy_n(w2.begin() + (size_t(o) * 14 + from) * taps, taps,
                      w2_kept.begin() + (size_t(o) * 16 + j) * taps);
      }
    ConvTiling t = default_conv_tiling(ctx().info(), k.kh, k.kw, 1, 16, out_c);
    t.algorithm = ConvAlgorithm::kWinograd;
    t.texel_loads = texel;
    DeviceConv conv1 = make_conv(ctx(), w1, bias1, out_c, 14, k.kh, k.kw, 1, k.kh / 2, k.kw / 2,
                                 Activation::kNone, "conv1", &t);
    DeviceConv conv2 = make_conv(ctx(), w2_kept, bias2, out_c, 16, k.kh, k.kw, 1, k.kh / 2,
                                 k.kw / 2, Activation::kNone, "conv2", &t);
    DeviceTensor v = kept_input_buffer(conv1, h, w, 6);
    const WinogradInput kept{k.kh, k.kw, k.kh / 2, k.kw / 2, 1, h, w, 6, texel, &v.buffer};
    DeviceTensor out1 = make_tensor(ctx(), 1, out_c, h, w, "out1");
    DeviceTensor out2 = make_tensor(ctx(), 1, out_c, h, w, "out2");
    run([&](rt::Sequence& seq) {
      winograd_transform(ctx(), seq, kept, 0, {all_of(da)});
      winograd_transform(ctx(), seq, kept, 2, {all_of(db)});
      winograd_transform(ctx(), seq, kept, 4, {all_of(dc)});
      winograd_conv_from(ctx(), seq, conv1, kept, 0, all_of(out1));
      winograd_conv_from(ctx(), seq, conv2, kept, 2, all_of(out2));
    });
    // The bound of WinogradMatchesReference (the same transforms on sums of 126 terms).
    expect_close(download(out1), want1.data, {1e-5, 1e-5}, what + " conv 1");
    expect_close(download(out2), want2.data, {1e-5, 1e-5}, what + " conv 2");
  }
}

// The GRU's q half fused as the update block runs it: r * h transformed into V without being
// stored, and h = (1 - z) h + z tanh(conv([r h, x])) written in place by q's output stage.
// Against the reference conv of the stored product and the update written out, for every
// kernel shape, texel and storage loads.
TEST_F(OpsTest, FusedGruWinogradMatchesReference) {
  const int h = 9, w = 14, hd = 8, xd = 6;
  const ref::Tensor zr = random_tensor(1, 2 * hd, h, w, 411, 0.f, 1.f),
                    hidden = random_tensor(1, hd, h, w, 412), x = random_tensor(1, xd, h, w, 413);
  ref::Tensor rh = random_tensor(1, hd, h, w, 414);
  const size_t plane = size_t(h) * w;
  for (size_t i = 0; i < hd * plane; ++i) rh.data[i] = zr.data[hd * plane + i] * hidden.data[i];
  for (const WinogradCase& k : winograd_cases()) {
    const bool texel = k.texel;
    const std::string& what = k.name;
    const int taps = k.kh * k.kw, in_c = hd + xd;
    const float bound = std::sqrt(3.f / float(in_c * taps));
    auto weights = random_floats(size_t(hd) * in_c * taps, 415, -bound, bound);
    auto bias = random_floats(hd, 416);
    const ref::Tensor q =
        ref::conv2d({&rh, &x}, weights, bias, hd, k.kh, k.kw,
                    ref::Conv2dParams{1, k.kh / 2, k.kw / 2, ref::Activation::kTanh});
    std::vector<float> want(hd * plane);
    for (size_t i = 0; i < want.size(); ++i) {
      const float z = zr.data[i];
      want[i] = (1.f - z) * hidden.data[i] + z * q.data[i];
    }
    ConvTiling t = default_conv_tiling(ctx().info(), k.kh, k.kw, 1, in_c, hd);
    t.algorithm = ConvAlgorithm::kWinograd;
    t.texel_loads = texel;
    // In V's order: r h's 8 channels (2 blocks), x's 6 and 2 zeros.
    std::vector<float> kept_weights(size_t(hd) * 16 * taps, 0.f);
    for (int o = 0; o < hd; ++o)
      std::copy_n(weights.begin() + size_t(o) * in_c * taps, in_c * taps,
                  kept_weights.begin() + size_t(o) * 16 * taps);
    DeviceConv conv = make_conv(ctx(), kept_weights, bias, hd, 16, k.kh, k.kw, 1, k.kh / 2,
                                k.kw / 2, Activation::kTanh, "q", &t);
    DeviceTensor v = kept_input_buffer(conv, h, w, 4);
    const WinogradInput kept{k.kh, k.kw, k.kh / 2, k.kw / 2, 1, h, w, 4, texel, &v.buffer};
    DeviceTensor dzr = upload(zr, "zr"), dh = upload(hidden, "h"), dx = upload(x, "x");
    const ChannelSlice z = slice(dzr, 0, hd), r = slice(dzr, hd, hd);
    run([&](rt::Sequence& seq) {
      winograd_transform_product(ctx(), seq, kept, 0, r, all_of(dh));
      winograd_transform(ctx(), seq, kept, 2, {all_of(dx)});
      winograd_conv_from(ctx(), seq, conv, kept, 0, all_of(dh), &z);
    });
    // The bound of WinogradMatchesReference; the update adds one rounding per value.
    expect_close(download(dh), want, {1e-5, 1e-5}, what);
  }
}

}  // namespace
}  // namespace vkflow::raft
