// Tests of the scalar reference: small cases checked by hand, then the torch-facing ops
// against PyTorch itself (tests/raft/torch_reference_cases.py).
#include "raft/reference/reference.hpp"

#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "runtime/error.hpp"
#include "support/test_support.hpp"

namespace vkflow::reference {
namespace {

using vkflow::testing::random_floats;

Tensor from_values(int n, int c, int h, int w, std::vector<float> values) {
  Tensor t(n, c, h, w);
  EXPECT_EQ(values.size(), t.size()) << "test tensor literal has the wrong length";
  t.data = std::move(values);
  return t;
}

Tensor random_tensor(int n, int c, int h, int w, uint32_t seed, float lo = -1.f, float hi = 1.f) {
  Tensor t(n, c, h, w);
  t.data = random_floats(t.size(), seed, lo, hi);
  return t;
}

float max_abs_difference(const std::vector<float>& a, const std::vector<float>& b) {
  EXPECT_EQ(a.size(), b.size());
  float worst = 0.f;
  for (size_t i = 0; i < std::min(a.size(), b.size()); ++i) {
    const float d = std::fabs(a[i] - b[i]);
    if (!(d <= worst)) worst = d;  // also catches NaN
  }
  return worst;
}

// ---------------------------------------------------------------------------------------
// conv2d

TEST(ReferenceConv2d, OneByOneIsAMatmulWithBias) {
  // Two pixels, two input channels: out[o][p] = Σ_i W[o][i] in[i][p] + b[o].
  const Tensor x = from_values(1, 2, 1, 2, {1.f, 2.f, /*channel 1*/ 3.f, 4.f});
  const std::vector<float> weight = {1.f, 10.f, /*row 1*/ -2.f, 0.5f, /*row 2*/ 0.f, -1.f};
  const std::vector<float> bias = {0.5f, 1.f, -3.f};
  const Tensor out = conv2d({&x}, weight, bias, 3, 1, 1, {});
  ASSERT_EQ(out.c, 3);
  ASSERT_EQ(out.h, 1);
  ASSERT_EQ(out.w, 2);
  // Small integers and halves: every value is exact in float, so compare exactly.
  EXPECT_EQ(out.at(0, 0, 0, 0), 1 * 1 + 10 * 3 + 0.5f);
  EXPECT_EQ(out.at(0, 0, 0, 1), 1 * 2 + 10 * 4 + 0.5f);
  EXPECT_EQ(out.at(0, 1, 0, 0), -2 * 1 + 0.5f * 3 + 1);
  EXPECT_EQ(out.at(0, 1, 0, 1), -2 * 2 + 0.5f * 4 + 1);
  EXPECT_EQ(out.at(0, 2, 0, 0), -3.f - 3.f);
  EXPECT_EQ(out.at(0, 2, 0, 1), -4.f - 3.f);
}

TEST(ReferenceConv2d, ThreeByThreeOfADeltaIsTheFlippedKernel) {
  Tensor delta(1, 1, 5, 5);
  delta.at(0, 0, 2, 2) = 1.f;
  const std::vector<float> kernel = {1, 2, 3, 4, 5, 6, 7, 8, 9};
  Conv2dParams params;
  params.pad_y = params.pad_x = 1;
  const Tensor out = conv2d({&delta}, kernel, {}, 1, 3, 3, params);
  ASSERT_EQ(out.h, 5);
  ASSERT_EQ(out.w, 5);
  for (int y = 0; y < 5; ++y)
    for (int x = 0; x < 5; ++x) {
      // Cross-correlation: out(y, x) = k(2 - (y - 1), 2 - (x - 1)) around the delta.
      const bool near = y >= 1 && y <= 3 && x >= 1 && x <= 3;
      const float expected = near ? kernel[(3 - y) * 3 + (3 - x)] : 0.f;
      EXPECT_EQ(out.at(0, 0, y, x), expected) << "at y=" << y << " x=" << x;
    }
}

TEST(ReferenceConv2d, ZeroPaddingIsPerAxis) {
  // A 1×3 kernel of ones with pad (0, 1) on a 2×3 ramp: the row sums of a window that
  // falls off the left and right edge onto zeros; no rows are added.
  const Tensor x = from_values(1, 1, 2, 3, {1, 2, 3, 4, 5, 6});
  Conv2dParams params;
  params.pad_x = 1;
  const Tensor out = conv2d({&x}, {1, 1, 1}, {}, 1, 1, 3, params);
  ASSERT_EQ(out.h, 2);
  ASSERT_EQ(out.w, 3);
  EXPECT_EQ(out.data, (std::vector<float>{3, 6, 5, 9, 15, 11}));
}

TEST(ReferenceConv2d, StridedOutputSizesFloor) {
  const Tensor x = random_tensor(2, 3, 13, 12, 1);
  struct Case {
    int k, stride, pad, expected_h, expected_w;
  };
  // floor((H + 2p - k) / s) + 1 for the shapes RAFT uses (7×7 stem, 3×3, 1×1 skip).
  for (const Case& c : {Case{7, 2, 3, 7, 6}, Case{3, 2, 1, 7, 6}, Case{1, 2, 0, 7, 6},
                        Case{3, 1, 1, 13, 12}, Case{3, 3, 0, 4, 4}}) {
    Conv2dParams params;
    params.stride = c.stride;
    params.pad_y = params.pad_x = c.pad;
    const std::vector<float> weight(static_cast<size_t>(4) * 3 * c.k * c.k, 0.1f);
    const Tensor out = conv2d({&x}, weight, {}, 4, c.k, c.k, params);
    EXPECT_EQ(out.n, 2);
    EXPECT_EQ(out.c, 4);
    EXPECT_EQ(out.h, c.expected_h) << "k=" << c.k << " s=" << c.stride;
    EXPECT_EQ(out.w, c.expected_w) << "k=" << c.k << " s=" << c.stride;
  }
}

TEST(ReferenceConv2d, ConcatenatedInputsEqualOneTensor) {
  const Tensor a = random_tensor(1, 2, 6, 5, 2);
  const Tensor b = random_tensor(1, 3, 6, 5, 3);
  Tensor joined(1, 5, 6, 5);
  std::copy(a.data.begin(), a.data.end(), joined.data.begin());
  std::copy(b.data.begin(), b.data.end(), joined.data.begin() + static_cast<long>(a.size()));
  const std::vector<float> weight = random_floats(4 * 5 * 3 * 3, 4);
  const std::vector<float> bias = random_floats(4, 5);
  Conv2dParams params;
  params.pad_y = params.pad_x = 1;
  // Same products summed in the same order: bit-identical.
  EXPECT_EQ(conv2d({&a, &b}, weight, bias, 4, 3, 3, params).data,
            conv2d({&joined}, weight, bias, 4, 3, 3, params).data);
}

TEST(ReferenceConv2d, ActivationFollowsTheBias) {
  const Tensor x(1, 1, 1, 1, 5.f);
  const std::vector<float> zero_weight = {0.f};
  auto with = [&](Activation activation, float bias) {
    Conv2dParams params;
    params.activation = activation;
    return conv2d({&x}, zero_weight, {bias}, 1, 1, 1, params).data[0];
  };
  EXPECT_EQ(with(Activation::kNone, -2.f), -2.f);
  EXPECT_EQ(with(Activation::kRelu, -2.f), 0.f);
  EXPECT_EQ(with(Activation::kRelu, 2.f), 2.f);
  EXPECT_EQ(with(Activation::kSigmoid, 0.f), 0.5f);
  // tanh/sigmoid of ±1 computed in double then rounded: within 1 float ulp.
  EXPECT_FLOAT_EQ(with(Activation::kSigmoid, 1.f),
                  static_cast<float>(1.0 / (1.0 + std::exp(-1.0))));
  EXPECT_FLOAT_EQ(with(Activation::kTanh, -1.f), static_cast<float>(std::tanh(-1.0)));
}

TEST(ReferenceConv2d, RejectsBadShapesAsErrors) {
  const Tensor a(1, 2, 4, 4), b(1, 1, 4, 5);
  auto mismatched = capture([&] {
    return conv2d({&a, &b}, std::vector<float>(3 * 9), {}, 1, 3, 3, {});
  });
  ASSERT_FALSE(mismatched.ok());
  EXPECT_EQ(mismatched.error().code, ErrorCode::kInvalidArgument);
  auto short_weight =
      capture([&] { return conv2d({&a}, std::vector<float>(17), {}, 1, 3, 3, {}); });
  ASSERT_FALSE(short_weight.ok());
  EXPECT_EQ(short_weight.error().code, ErrorCode::kInvalidArgument);
}

// ---------------------------------------------------------------------------------------
// norms and elementwise ops

TEST(ReferenceNorm, InstanceNormHasZeroMeanUnitVariancePerPlane) {
  const Tensor x = random_tensor(2, 3, 7, 9, 6, -3.f, 5.f);
  const Tensor out = instance_norm(x, false);
  for (int n = 0; n < 2; ++n)
    for (int c = 0; c < 3; ++c) {
      double sum = 0, squares = 0;
      for (int y = 0; y < 7; ++y)
        for (int xx = 0; xx < 9; ++xx) sum += out.at(n, c, y, xx);
      const double mean = sum / 63;
      for (int y = 0; y < 7; ++y)
        for (int xx = 0; xx < 9; ++xx) squares += std::pow(out.at(n, c, y, xx) - mean, 2);
      // Float outputs of magnitude ~2: the mean of 63 of them is exact to ~1e-7; the
      // variance is var/(var+eps) = 1 - eps/var, and var ≈ 5 here, so 1e-5 covers both.
      EXPECT_NEAR(mean, 0.0, 1e-6);
      EXPECT_NEAR(squares / 63, 1.0, 1e-5);
    }
  const Tensor with_relu = instance_norm(x, true);
  for (size_t i = 0; i < out.size(); ++i) EXPECT_EQ(with_relu.data[i], std::max(out.data[i], 0.f));
}

TEST(ReferenceNorm, InstanceNormOfAConstantPlaneIsZero) {
  const Tensor out = instance_norm(Tensor(1, 2, 3, 3, 4.f), false);
  for (float v : out.data) EXPECT_EQ(v, 0.f);  // x - mean is exactly 0; eps keeps it finite
}

TEST(ReferenceNorm, BatchNormByHand) {
  const Tensor x = from_values(1, 2, 1, 2, {1.f, 3.f, 10.f, -10.f});
  // Channel 0: 2 * (x - 1) / sqrt(4) + 0.5; channel 1: (x - 0) / sqrt(1) - 1. eps = 0 keeps
  // the arithmetic exact.
  const Tensor out = batch_norm(x, {2.f, 1.f}, {0.5f, -1.f}, {1.f, 0.f}, {4.f, 1.f}, 0.f);
  EXPECT_EQ(out.data, (std::vector<float>{0.5f, 2.5f, 9.f, -11.f}));
}

TEST(ReferenceElementwise, AddReluMultiplyGruSplit) {
  const Tensor a = from_values(1, 1, 1, 4, {1.f, -2.f, 0.5f, -0.25f});
  const Tensor b = from_values(1, 1, 1, 4, {1.f, 1.f, -1.f, 2.f});
  EXPECT_EQ(add_relu(a, b).data, (std::vector<float>{2.f, 0.f, 0.f, 1.75f}));
  EXPECT_EQ(multiply(a, b).data, (std::vector<float>{1.f, -2.f, -0.5f, -0.5f}));
  const Tensor z = from_values(1, 1, 1, 4, {0.f, 1.f, 0.5f, 0.25f});
  // (1 - z) h + z q with h = a, q = b.
  EXPECT_EQ(gru_update(a, z, b).data, (std::vector<float>{1.f, 1.f, -0.25f, 0.3125f}));

  const Tensor x = from_values(1, 3, 1, 2, {0.5f, -1.f, 2.f, -2.f, -3.f, 4.f});
  Tensor hidden, context;
  split_context(x, 1, hidden, context);
  ASSERT_EQ(hidden.c, 1);
  ASSERT_EQ(context.c, 2);
  EXPECT_FLOAT_EQ(hidden.data[0], std::tanh(0.5f));
  EXPECT_FLOAT_EQ(hidden.data[1], std::tanh(-1.f));
  EXPECT_EQ(context.data, (std::vector<float>{2.f, 0.f, 0.f, 4.f}));
}

TEST(ReferenceElementwise, UpdateCoordsReturnsFlowFromTheGrid) {
  Tensor coords = from_values(1, 2, 1, 2, {0.f, 1.f, /*y*/ 0.f, 0.f});
  const Tensor delta = from_values(1, 2, 1, 2, {0.5f, -2.f, /*y*/ 3.f, 1.f});
  const Tensor flow = update_coords(coords, delta);
  EXPECT_EQ(coords.data, (std::vector<float>{0.5f, -1.f, 3.f, 1.f}));
  EXPECT_EQ(flow.data, (std::vector<float>{0.5f, -2.f, 3.f, 1.f}));
  // A second step accumulates: flow is relative to the grid, not the last position.
  const Tensor flow2 = update_coords(coords, delta);
  EXPECT_EQ(flow2.data, (std::vector<float>{1.f, -4.f, 6.f, 2.f}));
}

// ---------------------------------------------------------------------------------------
// correlation

TEST(ReferenceCorrelation, VolumeIsScaledDotProduct) {
  // C = 4, so the scale 1/sqrt(C) = 0.5 is exact.
  const Tensor f1 = from_values(1, 4, 1, 2, {1, 0, 2, 1, 3, 0, 4, -1});
  const Tensor f2 = from_values(1, 4, 1, 2, {1, 2, 1, 0, 1, 1, 1, -2});
  const Tensor vol = correlation_volume(f1, f2);
  ASSERT_EQ(vol.n, 2);
  ASSERT_EQ(vol.h, 1);
  ASSERT_EQ(vol.w, 2);
  // f1(p0) = (1,2,3,4), f1(p1) = (0,1,0,-1); f2(q0) = (1,1,1,1), f2(q1) = (2,0,1,-2).
  EXPECT_EQ(vol.at(0, 0, 0, 0), 0.5f * 10);
  EXPECT_EQ(vol.at(0, 0, 0, 1), 0.5f * (2 + 3 - 8));
  EXPECT_EQ(vol.at(1, 0, 0, 0), 0.5f * 0);
  EXPECT_EQ(vol.at(1, 0, 0, 1), 0.5f * 2);
}

TEST(ReferenceCorrelation, AvgPoolFloorsOddSizes) {
  const Tensor x = from_values(1, 1, 3, 5, {1, 2, 3, 4, 99, 5, 6, 7, 8, 99, 99, 99, 99, 99, 99});
  const Tensor out = avg_pool2x2(x);
  ASSERT_EQ(out.h, 1);
  ASSERT_EQ(out.w, 2);
  EXPECT_EQ(out.data, (std::vector<float>{3.5f, 5.5f}));  // the 99s are dropped
}

TEST(ReferenceBilinear, IntegerCoordinatesReturnThePixel) {
  const std::vector<float> plane = random_floats(4 * 6, 7);
  for (int y = 0; y < 4; ++y)
    for (int x = 0; x < 6; ++x)
      EXPECT_EQ(sample_bilinear_zero(plane.data(), 4, 6, float(x), float(y)), plane[y * 6 + x]);
}

TEST(ReferenceBilinear, OutsideTapsContributeZeroWithoutRenormalising) {
  const std::vector<float> plane = {1, 2, 3, 4, 5, 6};  // 2 rows × 3 columns
  // Half a pixel left of column 0: half weight on the in-range tap, the other half is zero.
  EXPECT_EQ(sample_bilinear_zero(plane.data(), 2, 3, -0.5f, 1.f), 0.5f * 4);
  EXPECT_EQ(sample_bilinear_zero(plane.data(), 2, 3, 2.25f, 0.f), 0.75f * 3);
  EXPECT_EQ(sample_bilinear_zero(plane.data(), 2, 3, 1.f, -0.25f), 0.75f * 2);
  EXPECT_EQ(sample_bilinear_zero(plane.data(), 2, 3, 2.5f, 1.5f), 0.25f * 6);  // corner
  // Centre of four pixels: their mean (halves and quarters are exact).
  EXPECT_EQ(sample_bilinear_zero(plane.data(), 2, 3, 0.5f, 0.5f), (1 + 2 + 4 + 5) / 4.f);
  for (auto [x, y] : std::vector<std::pair<float, float>>{
           {-1.f, 0.f}, {3.f, 1.f}, {1.f, -1.f}, {1.f, 2.f}, {-40.f, 9.f}, {1e30f, 0.f}}) {
    EXPECT_EQ(sample_bilinear_zero(plane.data(), 2, 3, x, y), 0.f) << x << "," << y;
  }
  EXPECT_EQ(sample_bilinear_zero(plane.data(), 2, 3, std::numeric_limits<float>::quiet_NaN(), 0.f),
            0.f);
}

// A volume whose plane for pixel p at level l holds 100 p + 7000 l + 10 qx + qy. The values
// are linear in (qx, qy), which bilinear interpolation reproduces exactly, so every lookup
// has a closed form.
std::vector<Tensor> encoded_pyramid(int h, int w, int levels) {
  std::vector<Tensor> pyramid;
  for (int l = 0; l < levels; ++l) {
    Tensor level(h * w, 1, h >> l, w >> l);
    for (int p = 0; p < h * w; ++p)
      for (int qy = 0; qy < level.h; ++qy)
        for (int qx = 0; qx < level.w; ++qx)
          level.at(p, 0, qy, qx) = float(100 * p + 7000 * l + 10 * qx + qy);
    pyramid.push_back(std::move(level));
  }
  return pyramid;
}

TEST(ReferenceLookup, ChannelOrderHasTheXOffsetSlow) {
  const int h = 8, w = 8, levels = 2, radius = 1;
  const std::vector<Tensor> pyramid = encoded_pyramid(h, w, levels);
  Tensor coords(1, 2, h, w);
  // Centres in [2, 4) keep every tap of both levels (8×8 and 4×4) inside the plane.
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      coords.at(0, 0, y, x) = 2.5f + 0.25f * float(x % 3);
      coords.at(0, 1, y, x) = 3.f + 0.25f * float(y % 4);
    }
  const Tensor out = corr_lookup(pyramid, coords, radius);
  ASSERT_EQ(out.c, levels * 9);
  ASSERT_EQ(out.h, h);
  ASSERT_EQ(out.w, w);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const float p = float(y * w + x);
      for (int l = 0; l < levels; ++l)
        for (int dx = -1; dx <= 1; ++dx)
          for (int dy = -1; dy <= 1; ++dy) {
            const float sx = coords.at(0, 0, y, x) / float(1 << l) + float(dx);
            const float sy = coords.at(0, 1, y, x) / float(1 << l) + float(dy);
            const int channel = l * 9 + (dx + 1) * 3 + (dy + 1);
            // Magnitudes below 14000 in float (ulp 0.001), four weighted taps: 0.01.
            EXPECT_NEAR(out.at(0, channel, y, x), 100.0 * p + 7000.0 * l + 10.0 * sx + sy, 0.01)
                << "pixel " << x << "," << y << " level " << l << " dx " << dx << " dy " << dy;
          }
    }
  // Spelled out once: channel 1 is (dx = -1, dy = 0), channel 3 is (dx = 0, dy = -1).
  const float cx = coords.at(0, 0, 0, 0), cy = coords.at(0, 1, 0, 0);
  EXPECT_NEAR(out.at(0, 1, 0, 0), 10 * (cx - 1) + cy, 0.01);
  EXPECT_NEAR(out.at(0, 3, 0, 0), 10 * cx + (cy - 1), 0.01);
}

TEST(ReferenceLookup, FarOutsideGivesZero) {
  const std::vector<Tensor> pyramid = encoded_pyramid(8, 8, 2);
  Tensor coords(1, 2, 8, 8, -20.f);
  const Tensor out = corr_lookup(pyramid, coords, 2);
  ASSERT_EQ(out.c, 2 * 25);
  for (float v : out.data) EXPECT_EQ(v, 0.f);
}

TEST(ReferenceLookup, OnTheFlyMatchesTheVolume) {
  const int c = 6, h = 12, w = 10, levels = 3, radius = 2;
  const Tensor f1 = random_tensor(1, c, h, w, 8);
  const Tensor f2 = random_tensor(1, c, h, w, 9);
  Tensor coords(1, 2, h, w);
  const std::vector<float> jitter = random_floats(2 * h * w, 10, -4.f, 4.f);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      coords.at(0, 0, y, x) = float(x) + jitter[y * w + x];
      coords.at(0, 1, y, x) = float(y) + jitter[h * w + y * w + x];
    }
  std::vector<Tensor> volumes = {correlation_volume(f1, f2)};
  std::vector<Tensor> fmaps = {f2};
  for (int l = 1; l < levels; ++l) {
    volumes.push_back(avg_pool2x2(volumes.back()));
    fmaps.push_back(avg_pool2x2(fmaps.back()));
  }
  const Tensor from_volume = corr_lookup(volumes, coords, radius);
  const Tensor on_the_fly = corr_lookup_on_the_fly(f1, fmaps, coords, radius);
  ASSERT_EQ(on_the_fly.c, from_volume.c);
  // Equal in real arithmetic; the two round differently (float volume and float taps vs one
  // double expression), ~1e-7 relative on values below ~3.
  EXPECT_LT(max_abs_difference(from_volume.data, on_the_fly.data), 2e-6f);
}

// ---------------------------------------------------------------------------------------
// upsampling

TEST(ReferenceUpsample, ConvexWithOneHotMaskPicksTheNeighbour) {
  const int h = 3, w = 4;
  const Tensor flow = random_tensor(1, 2, h, w, 11, -5.f, 5.f);
  for (int k = 0; k < 9; ++k) {
    // Logit 60 against 0: the other eight weights are e^-60 ≈ 1e-26 of it, far below float.
    Tensor mask(1, 576, h, w);
    for (int a = 0; a < 8; ++a)
      for (int b = 0; b < 8; ++b)
        for (int y = 0; y < h; ++y)
          for (int x = 0; x < w; ++x) mask.at(0, k * 64 + a * 8 + b, y, x) = 60.f;
    const Tensor up = convex_upsample(flow, mask);
    ASSERT_EQ(up.h, 8 * h);
    ASSERT_EQ(up.w, 8 * w);
    const int ky = k / 3, kx = k % 3;
    for (int y = 0; y < 8 * h; ++y)
      for (int x = 0; x < 8 * w; ++x) {
        const int ny = y / 8 + ky - 1, nx = x / 8 + kx - 1;
        const bool inside = ny >= 0 && ny < h && nx >= 0 && nx < w;
        for (int ch = 0; ch < 2; ++ch) {
          const float expected = inside ? 8.f * flow.at(0, ch, ny, nx) : 0.f;
          // Values ≤ 40 (float ulp 4e-6) plus the e^-60 leak of the other neighbours: 1e-5.
          EXPECT_NEAR(up.at(0, ch, y, x), expected, 1e-5) << "k " << k << " at " << x << "," << y;
        }
      }
  }
}

TEST(ReferenceUpsample, ConvexUsesTheSubpixelChannel) {
  // Only sub-pixel (a, b) = (2, 5) prefers the right neighbour; every other one the centre.
  const Tensor flow = from_values(1, 2, 1, 2, {1.f, 3.f, -1.f, -3.f});
  Tensor mask(1, 576, 1, 2);
  for (int s = 0; s < 64; ++s)
    for (int x = 0; x < 2; ++x) mask.at(0, 4 * 64 + s, 0, x) = 60.f;  // k = 4: centre
  mask.at(0, 4 * 64 + 2 * 8 + 5, 0, 0) = 0.f;
  mask.at(0, 5 * 64 + 2 * 8 + 5, 0, 0) = 60.f;  // k = 5: (h, w + 1)
  const Tensor up = convex_upsample(flow, mask);
  EXPECT_FLOAT_EQ(up.at(0, 0, 2, 5), 8.f * 3.f);
  EXPECT_FLOAT_EQ(up.at(0, 1, 2, 5), 8.f * -3.f);
  EXPECT_FLOAT_EQ(up.at(0, 0, 2, 4), 8.f * 1.f);
  EXPECT_FLOAT_EQ(up.at(0, 0, 5, 2), 8.f * 1.f);
}

TEST(ReferenceUpsample, ConvexWithUniformMaskAveragesWithZeroOutside) {
  const Tensor flow(1, 2, 2, 2, 1.f);
  const Tensor up = convex_upsample(flow, Tensor(1, 576, 2, 2));
  // Every output pixel of a 2×2 grid sees 4 of its 9 neighbours inside: 8 * 4 / 9.
  for (float v : up.data) EXPECT_FLOAT_EQ(v, 32.f / 9.f);
}

TEST(ReferenceUpsample, BilinearOfAConstantIsEightTimesIt) {
  Tensor flow(2, 2, 3, 5);
  for (int n = 0; n < 2; ++n)
    for (int c = 0; c < 2; ++c)
      for (int y = 0; y < 3; ++y)
        for (int x = 0; x < 5; ++x) flow.at(n, c, y, x) = c == 0 ? 1.5f + float(n) : -0.75f;
  const Tensor up = bilinear_upsample8(flow);
  ASSERT_EQ(up.h, 24);
  ASSERT_EQ(up.w, 40);
  for (int n = 0; n < 2; ++n)
    for (int y = 0; y < 24; ++y)
      for (int x = 0; x < 40; ++x) {
        // Weights sum to 1 in double before one rounding: exact for these dyadic values.
        EXPECT_EQ(up.at(n, 0, y, x), 8.f * (1.5f + float(n)));
        EXPECT_EQ(up.at(n, 1, y, x), -6.f);
      }
}

TEST(ReferenceUpsample, BilinearHitsTheCornersAndFollowsARamp) {
  const Tensor flow = random_tensor(1, 1, 4, 6, 12);
  const Tensor up = bilinear_upsample8(flow);
  EXPECT_EQ(up.at(0, 0, 0, 0), 8.f * flow.at(0, 0, 0, 0));
  EXPECT_EQ(up.at(0, 0, 0, 47), 8.f * flow.at(0, 0, 0, 5));
  EXPECT_EQ(up.at(0, 0, 31, 0), 8.f * flow.at(0, 0, 3, 0));
  EXPECT_EQ(up.at(0, 0, 31, 47), 8.f * flow.at(0, 0, 3, 5));

  // A horizontal ramp u = x: output column o samples x = o * 5 / 47 (align_corners).
  Tensor ramp(1, 1, 2, 6);
  for (int y = 0; y < 2; ++y)
    for (int x = 0; x < 6; ++x) ramp.at(0, 0, y, x) = float(x);
  const Tensor ramp_up = bilinear_upsample8(ramp);
  for (int o = 0; o < 48; ++o)
    EXPECT_NEAR(ramp_up.at(0, 0, 7, o), 8.0 * o * 5.0 / 47.0, 1e-5) << o;  // float of ≤ 40
}

// ---------------------------------------------------------------------------------------
// input preparation

TEST(ReferencePrepare, ReplicatesEdgesAndNormalises) {
  // 2×3 image with a row stride of 11 bytes (2 bytes of row padding that must be skipped).
  const int height = 2, width = 3;
  const size_t stride = 11;
  std::vector<uint8_t> rgb(stride * height, 77);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x)
      for (int c = 0; c < 3; ++c) rgb[y * stride + x * 3 + c] = uint8_t(40 * y + 10 * x + c);
  rgb[0] = 0;
  rgb[stride + 2 * 3 + 2] = 255;
  const int top = 1, bottom = 2, left = 3, right = 1;
  const Tensor out = prepare_image(rgb.data(), height, width, stride, top, bottom, left, right);
  ASSERT_EQ(out.n, 1);
  ASSERT_EQ(out.c, 3);
  ASSERT_EQ(out.h, height + top + bottom);
  ASSERT_EQ(out.w, width + left + right);
  for (int y = 0; y < out.h; ++y)
    for (int x = 0; x < out.w; ++x) {
      const int sy = std::clamp(y - top, 0, height - 1);
      const int sx = std::clamp(x - left, 0, width - 1);
      for (int c = 0; c < 3; ++c) {
        const float v = rgb[sy * stride + sx * 3 + c];
        EXPECT_EQ(out.at(0, c, y, x), 2.f * (v / 255.f) - 1.f) << x << "," << y << "," << c;
      }
    }
  EXPECT_EQ(out.at(0, 0, 0, 0), -1.f);                 // value 0, replicated into the corner
  EXPECT_EQ(out.at(0, 2, out.h - 1, out.w - 1), 1.f);  // value 255, replicated
  EXPECT_FLOAT_EQ(out.at(0, 1, 1, 3), 2.f * (1.f / 255.f) - 1.f);  // source (0, 0), green
}

// ---------------------------------------------------------------------------------------
// against PyTorch

struct Array {
  std::vector<int> dims;
  std::vector<float> values;
};

std::map<std::string, Array> read_torch_cases(const std::filesystem::path& dir) {
  std::map<std::string, Array> arrays;
  std::ifstream manifest(dir / "manifest.txt");
  std::string line;
  while (std::getline(manifest, line)) {
    std::istringstream fields(line);
    std::string name;
    Array array;
    fields >> name;
    size_t count = 1;
    for (int d; fields >> d;) {
      array.dims.push_back(d);
      count *= static_cast<size_t>(d);
    }
    array.values.resize(count);
    std::ifstream file(dir / (name + ".f32"), std::ios::binary);
    file.read(reinterpret_cast<char*>(array.values.data()),
              static_cast<std::streamsize>(count * sizeof(float)));
    if (file.gcount() != static_cast<std::streamsize>(count * sizeof(float))) {
      ADD_FAILURE() << "short file for " << name;
      continue;
    }
    arrays[name] = std::move(array);
  }
  return arrays;
}

Tensor as_tensor(const Array& array) {
  Tensor t;
  if (array.dims.size() != 4) {
    ADD_FAILURE() << "expected a 4-d array";
    return t;
  }
  t = Tensor(array.dims[0], array.dims[1], array.dims[2], array.dims[3]);
  t.data = array.values;
  return t;
}

bool python_has_torch() {
  const std::string probe =
      std::string("'") + VKFLOW_PYTHON + "' -c 'import torch' >/dev/null 2>&1";
  return std::system(probe.c_str()) == 0;
}

TEST(ReferenceAgainstTorch, ConvGridSampleLookupAndUpsampling) {
  if (!python_has_torch()) {
    if (vkflow::testing::in_ci()) FAIL() << VKFLOW_PYTHON << " cannot import torch";
    GTEST_SKIP() << VKFLOW_PYTHON << " cannot import torch";
  }
  const auto dir = std::filesystem::temp_directory_path() /
                   ("vkflow_reference_torch_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  // Removed on every exit path, including a failed ASSERT.
  struct RemoveOnExit {
    std::filesystem::path path;
    ~RemoveOnExit() {
      std::error_code ignored;
      std::filesystem::remove_all(path, ignored);
    }
  } cleanup{dir};
  const auto script = vkflow::testing::source_dir() / "tests/raft/torch_reference_cases.py";
  const std::string command =
      std::string("'") + VKFLOW_PYTHON + "' '" + script.string() + "' '" + dir.string() + "'";
  ASSERT_EQ(std::system(command.c_str()), 0) << command;
  auto arrays = read_torch_cases(dir);
  auto get = [&](const std::string& name) -> const Array& {
    static const Array missing;
    auto it = arrays.find(name);
    if (it == arrays.end()) {
      ADD_FAILURE() << "torch case missing: " << name;
      return missing;
    }
    return it->second;
  };

  // conv2d. Tolerance: |terms| ≤ 0.5 and up to 147 of them per output; torch (oneDNN)
  // sums in float in its own order (measured ≤ 1e-6); the activations are
  // 1-Lipschitz, so 1e-5 is a wide margin that still catches any wrong tap.
  struct ConvCase {
    const char* name;
    int inputs, kh, kw, stride, pad_y, pad_x;
    bool bias;
    Activation activation;
  };
  for (const ConvCase& c :
       {ConvCase{"conv_concat_s2", 2, 3, 3, 2, 1, 1, true, Activation::kRelu},
        ConvCase{"conv_1x5", 1, 1, 5, 1, 0, 2, true, Activation::kSigmoid},
        ConvCase{"conv_stem", 1, 7, 7, 2, 3, 3, false, Activation::kTanh},
        ConvCase{"conv_5x1_concat", 3, 5, 1, 1, 2, 0, true, Activation::kNone}}) {
    SCOPED_TRACE(c.name);
    const std::string name = c.name;
    std::vector<Tensor> inputs;
    for (int i = 0; i < c.inputs; ++i)
      inputs.push_back(as_tensor(get(name + "_in" + std::to_string(i))));
    std::vector<const Tensor*> pointers;
    for (const Tensor& t : inputs) pointers.push_back(&t);
    const Array& weight = get(name + "_weight");
    const Array& expected = get(name + "_out");
    ASSERT_EQ(weight.dims.size(), 4u);
    Conv2dParams params;
    params.stride = c.stride;
    params.pad_y = c.pad_y;
    params.pad_x = c.pad_x;
    params.activation = c.activation;
    const Tensor out =
        conv2d(pointers, weight.values, c.bias ? get(name + "_bias").values : std::vector<float>{},
               weight.dims[0], c.kh, c.kw, params);
    ASSERT_EQ((std::vector<int>{out.n, out.c, out.h, out.w}), expected.dims);
    EXPECT_LT(max_abs_difference(out.data, expected.values), 1e-5f);
  }

  {
    // grid_sample. Torch receives the coordinates normalised (RAFT's 2x/(W-1) - 1) and
    // unnormalises them again, a round trip of a few float ulps of values ≤ 8 (~2e-6 px);
    // times a slope ≤ 2 of this plane: 1e-5.
    SCOPED_TRACE("grid_sample");
    const Tensor plane = as_tensor(get("grid_plane"));
    const Array& xs = get("grid_x");
    const Array& ys = get("grid_y");
    const Array& expected = get("grid_out");
    ASSERT_EQ(xs.values.size(), expected.values.size());
    std::vector<float> out;
    for (size_t i = 0; i < xs.values.size(); ++i)
      out.push_back(
          sample_bilinear_zero(plane.data.data(), plane.h, plane.w, xs.values[i], ys.values[i]));
    EXPECT_LT(max_abs_difference(out, expected.values), 1e-5f);
    size_t zeros = 0;
    for (float v : expected.values) zeros += v == 0.f;
    EXPECT_GT(zeros, 10u) << "the case should include fully outside samples";
  }

  {
    // RAFT's lookup: volume, pooling and grid_sample in torch. Correlation values ≤ ~3, with
    // the same normalisation round trip as above plus float matmul rounding (measured
    // 7e-7): 5e-6.
    SCOPED_TRACE("corr_lookup");
    const Tensor f1 = as_tensor(get("lookup_fmap1"));
    const Tensor f2 = as_tensor(get("lookup_fmap2"));
    const Tensor coords = as_tensor(get("lookup_coords"));
    const Array& expected = get("lookup_out");
    std::vector<Tensor> volumes = {correlation_volume(f1, f2)};
    std::vector<Tensor> fmaps = {f2};
    for (int l = 1; l < 3; ++l) {
      volumes.push_back(avg_pool2x2(volumes.back()));
      fmaps.push_back(avg_pool2x2(fmaps.back()));
    }
    const Tensor out = corr_lookup(volumes, coords, 2);
    ASSERT_EQ((std::vector<int>{out.n, out.c, out.h, out.w}), expected.dims);
    EXPECT_LT(max_abs_difference(out.data, expected.values), 5e-6f);
    const Tensor fly = corr_lookup_on_the_fly(f1, fmaps, coords, 2);
    EXPECT_LT(max_abs_difference(fly.data, expected.values), 5e-6f);
  }

  {
    // Convex upsampling: outputs ≤ 32 (float ulp 4e-6) from torch's float softmax and sum
    // of 9 terms (measured 6e-6): 3e-5.
    SCOPED_TRACE("convex_upsample");
    const Tensor out =
        convex_upsample(as_tensor(get("convex_flow")), as_tensor(get("convex_mask")));
    const Array& expected = get("convex_out");
    ASSERT_EQ((std::vector<int>{out.n, out.c, out.h, out.w}), expected.dims);
    EXPECT_LT(max_abs_difference(out.data, expected.values), 3e-5f);
  }

  {
    // Bilinear ×8: torch forms the source coordinate as float(5/47) * o, off by up to
    // ~3e-7 px; with slopes up to 8 per pixel and the ×8 that is ~2e-5, plus interpolation
    // rounding of values ≤ 32 (measured 1e-5): 5e-5.
    SCOPED_TRACE("bilinear_upsample8");
    const Tensor out = bilinear_upsample8(as_tensor(get("bilinear_flow")));
    const Array& expected = get("bilinear_out");
    ASSERT_EQ((std::vector<int>{out.n, out.c, out.h, out.w}), expected.dims);
    EXPECT_LT(max_abs_difference(out.data, expected.values), 5e-5f);
  }
}

}  // namespace
}  // namespace vkflow::reference
