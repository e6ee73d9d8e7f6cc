// io::resample: the sizes --scale and --max-side ask for, and the flow of a resized pair
// brought back to the input's size (values derived by hand).
#include <gtest/gtest.h>

#include "vkflow/io/resample.hpp"

namespace vkflow::io {
namespace {

TEST(Resample, SizesRoundAndNeverEnlargeWithinAMaximum) {
  EXPECT_EQ(scaled_size(1242, 375, 0.5).width, 621);
  EXPECT_EQ(scaled_size(1242, 375, 0.5).height, 188);  // 187.5 rounds away from zero
  EXPECT_EQ(scaled_size(3, 3, 0.01).width, 1);         // never 0
  const ScaledSize within = size_within(4000, 3000, 1024);
  EXPECT_EQ(within.width, 1024);
  EXPECT_EQ(within.height, 768);
  const ScaledSize portrait = size_within(300, 5000, 1000);
  EXPECT_EQ(portrait.width, 60);
  EXPECT_EQ(portrait.height, 1000);
  const ScaledSize small = size_within(640, 480, 1024);  // already within: unchanged
  EXPECT_EQ(small.width, 640);
  EXPECT_EQ(small.height, 480);
}

TEST(Resample, FlowVectorsScaleWithTheirAxis) {
  FlowField flow = make_flow_field(50, 40);
  for (size_t i = 0; i < flow.uv.size(); i += 2) {
    flow.uv[i] = 3.f;
    flow.uv[i + 1] = -2.f;
  }
  const auto resized = resize_flow(flow, 100, 60);  // x2 across, x1.5 down
  ASSERT_TRUE(resized.ok()) << resized.error().message;
  ASSERT_EQ(resized->width, 100);
  ASSERT_EQ(resized->height, 60);
  for (size_t i = 0; i < resized->uv.size(); i += 2) {
    ASSERT_FLOAT_EQ(resized->uv[i], 6.f) << i;
    ASSERT_FLOAT_EQ(resized->uv[i + 1], -3.f) << i;
  }
  EXPECT_EQ(resized->valid, std::vector<uint8_t>(100 * 60, 1));
}

TEST(Resample, FlowIsInterpolatedAtPixelCentres) {
  // u = x on 4 columns; doubled, output column X samples source x = (X + 0.5) / 2 - 0.5,
  // clamped at the borders, and the vector doubles with the axis.
  FlowField flow = make_flow_field(4, 1);
  for (int x = 0; x < 4; ++x) flow.uv[2 * x] = float(x);
  const auto resized = resize_flow(flow, 8, 1);
  ASSERT_TRUE(resized.ok());
  const float expected[8] = {0, 0.5f, 1.5f, 2.5f, 3.5f, 4.5f, 5.5f, 6};
  for (int x = 0; x < 8; ++x) EXPECT_NEAR(resized->uv[2 * x], expected[x], 1e-3f) << x;
}

TEST(Resample, ImagesAverageWhenShrinking) {
  Image image = make_image(4, 2);
  for (size_t i = 0; i < image.rgb.size(); ++i) image.rgb[i] = (i / 3) % 2 ? 200 : 100;
  const auto half = resize_image(image, 2, 1);
  ASSERT_TRUE(half.ok());
  for (const uint8_t value : half->rgb) EXPECT_EQ(value, 150);  // area mean of 100 and 200
}

TEST(Resample, RefusesBadSizesAndInconsistentInputs) {
  const Image image = make_image(8, 8);
  EXPECT_EQ(resize_image(image, 0, 8).error().code, ErrorCode::kInvalidArgument);
  EXPECT_EQ(resize_image(Image{8, 8, {}}, 4, 4).error().code, ErrorCode::kInvalidArgument);
  FlowField flow = make_flow_field(8, 8);
  EXPECT_EQ(resize_flow(flow, 4, -1).error().code, ErrorCode::kInvalidArgument);
  flow.uv.pop_back();
  EXPECT_EQ(resize_flow(flow, 4, 4).error().code, ErrorCode::kInvalidArgument);
}

}  // namespace
}  // namespace vkflow::io
