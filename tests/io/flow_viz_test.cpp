#include "vkflow/io/flow_viz.hpp"

#include <cmath>
#include <cstdlib>
#include <numbers>

#include "io_test_util.hpp"
#include "support/test_support.hpp"

namespace vkflow::io {
namespace {

Rgb pixel(const Image& image, int x, int y) {
  const uint8_t* p = image.rgb.data() + (static_cast<size_t>(y) * image.width + x) * 3;
  return {p[0], p[1], p[2]};
}

FlowField uniform_flow(int width, int height, float u, float v) {
  FlowField flow = make_flow_field(width, height);
  for (size_t i = 0; i < flow.valid.size(); ++i) {
    flow.uv[2 * i] = u;
    flow.uv[2 * i + 1] = v;
  }
  return flow;
}

// The six segment starts of the 55-hue wheel (RY 15, YG 6, GC 4, CB 11, BM 13, MR 6):
// columns 0, 15, 21, 25, 36 and 49 are pure red, yellow, green, cyan, blue and magenta.
struct Anchor {
  int column;
  Rgb color;
};
constexpr Anchor kAnchors[] = {{0, {255, 0, 0}},    {15, {255, 255, 0}}, {21, {0, 255, 0}},
                               {25, {0, 255, 255}}, {36, {0, 0, 255}},   {49, {255, 0, 255}}};

// The flow direction whose hue lands exactly on wheel column k:
// atan2(−v, −u)/π = 2k/54 − 1.
void direction_of_column(int column, double radius, float& u, float& v) {
  const double angle = std::numbers::pi * (2.0 * column / (kColorWheelSize - 1) - 1.0);
  u = static_cast<float>(-radius * std::cos(angle));
  v = static_cast<float>(-radius * std::sin(angle));
}

TEST(FlowViz, WheelHasTheMiddleburyAnchors) {
  const auto& wheel = color_wheel();
  for (const Anchor& anchor : kAnchors)
    EXPECT_EQ(wheel[anchor.column], anchor.color) << anchor.column;
  // Ramp inside the first segment: G = floor(255·i/15).
  EXPECT_EQ(wheel[7], (Rgb{255, 119, 0}));
  EXPECT_EQ(wheel[54], (Rgb{255, 0, 43}));  // last magenta→red step: B = 255 − floor(255·5/6)
}

TEST(FlowViz, PrimaryDirectionsAtUnitRadiusGiveTheAnchorColours) {
  for (const Anchor& anchor : kAnchors) {
    float u, v;
    // Just inside the unit circle: at exactly 1 a float direction may round to 1 + 1e-7 and
    // be dimmed. 1e-4 less desaturates by 255e-4 and truncation may then lose one level.
    direction_of_column(anchor.column, 1.0 - 1e-4, u, v);
    const Rgb color = flow_color(u, v);
    EXPECT_NEAR(color.r, anchor.color.r, 1) << "column " << anchor.column;
    EXPECT_NEAR(color.g, anchor.color.g, 1) << "column " << anchor.column;
    EXPECT_NEAR(color.b, anchor.color.b, 1) << "column " << anchor.column;
    // Out of range (radius 1.5): the anchor dimmed by 0.75, truncated (255 → 191).
    direction_of_column(anchor.column, 1.5, u, v);
    const Rgb dimmed = flow_color(u, v);
    EXPECT_NEAR(dimmed.r, anchor.color.r * 3 / 4, 1) << "column " << anchor.column;
    EXPECT_NEAR(dimmed.g, anchor.color.g * 3 / 4, 1) << "column " << anchor.column;
    EXPECT_NEAR(dimmed.b, anchor.color.b * 3 / 4, 1) << "column " << anchor.column;
  }
}

TEST(FlowViz, AxisDirectionsAreExact) {
  // These directions are exact in floating point, so the colours are too:
  // u = 1 (right): hue −1 → column 0, red.
  EXPECT_EQ(flow_color(1, 0), (Rgb{255, 0, 0}));
  // v = 1 (down): hue −1/2 → column 13.5, halfway between G 221 and 238 → 229.
  EXPECT_EQ(flow_color(0, 1), (Rgb{255, 229, 0}));
  // u = −1 (left): hue 0 → column 27 = cyan→blue step 2: G = 255 − floor(510/11) = 209.
  EXPECT_EQ(flow_color(-1, 0), (Rgb{0, 209, 255}));
  // v = −1 (up): hue 1/2 → column 40.5, halfway between R 78 and 98 → 88.
  EXPECT_EQ(flow_color(0, -1), (Rgb{88, 0, 255}));
  // Half radius desaturates halfway: 255 − 0.5·255 = 127.5 → 127.
  EXPECT_EQ(flow_color(0.5f, 0), (Rgb{255, 127, 127}));
  EXPECT_EQ(flow_color(2, 0), (Rgb{191, 0, 0}));  // dimmed ×0.75
  EXPECT_EQ(flow_color(0, 0), (Rgb{255, 255, 255}));
  EXPECT_EQ(flow_color(NAN, 0), (Rgb{0, 0, 0}));
}

TEST(FlowViz, FlowToColorNormalisesByTheLargestValidRadius) {
  FlowField flow = make_flow_field(4, 1);
  flow.uv = {0, 0, 2, 0, 4, 0, 100, 0};
  flow.valid = {1, 1, 1, 0};  // the 100 px pixel is invalid: ignored for the maximum
  const Image image = flow_to_color(flow);
  ASSERT_EQ(image.width, 4);
  EXPECT_EQ(pixel(image, 0, 0), (Rgb{255, 255, 255}));  // zero flow is white
  EXPECT_EQ(pixel(image, 1, 0), (Rgb{255, 127, 127}));  // half the maximum
  EXPECT_EQ(pixel(image, 2, 0), (Rgb{255, 0, 0}));      // the maximum
  EXPECT_EQ(pixel(image, 3, 0), (Rgb{0, 0, 0}));        // invalid is black
  const Image fixed = flow_to_color(flow, 2.f);         // a fixed radius, as for video
  EXPECT_EQ(pixel(fixed, 1, 0), (Rgb{255, 0, 0}));
  EXPECT_EQ(pixel(fixed, 2, 0), (Rgb{191, 0, 0}));
  const Image all_zero = flow_to_color(make_flow_field(3, 2));
  EXPECT_EQ(all_zero.rgb, std::vector<uint8_t>(3 * 2 * 3, 255));
}

TEST(FlowViz, LegendDrawsTheWheelInTheCorner) {
  Image image = make_image(200, 100, 50, 50, 50);
  draw_color_wheel_legend(image, 64, Corner::kTopRight);
  // Disc of diameter 64 with margin 4: x in [132, 196), y in [4, 68); centre (164, 36).
  const Rgb centre = pixel(image, 164, 36);
  EXPECT_GE(std::min({centre.r, centre.g, centre.b}), 240);  // near-zero flow: white
  EXPECT_EQ(pixel(image, 192, 36).r, 255);                   // pointing right: red
  EXPECT_LT(pixel(image, 192, 36).g, 60);
  EXPECT_LT(pixel(image, 136, 36).r, 60);              // pointing left: cyan-blue
  EXPECT_EQ(pixel(image, 10, 90), (Rgb{50, 50, 50}));  // far away: untouched
  EXPECT_EQ(pixel(image, 133, 5), (Rgb{50, 50, 50}));  // box corner outside the disc
}

TEST(FlowViz, ArrowsFollowTheFlowAndScaleToTheFrame) {
  const FlowField flow = uniform_flow(64, 64, 8, 0);
  const Image black = make_image(64, 64);
  const Image arrows = draw_flow_arrows(black, flow, 16, 1.f, Rgb{0, 255, 0});
  // Arrow from the centre of grid pixel (8, 8) to 8 px right of it.
  EXPECT_GT(pixel(arrows, 12, 8).g, 100);
  EXPECT_EQ(pixel(arrows, 12, 8).r, 0);
  EXPECT_EQ(pixel(arrows, 4, 3), (Rgb{0, 0, 0}));  // between arrows: untouched

  // A frame twice the flow's size: the same arrow, twice as long, at twice the position.
  const Image big = draw_flow_arrows(make_image(128, 128), flow, 16, 1.f, Rgb{0, 255, 0});
  EXPECT_GT(pixel(big, 27, 17).g, 100);
  EXPECT_GT(pixel(big, 31, 17).g, 100);

  FlowField invalid = flow;
  invalid.valid.assign(invalid.valid.size(), 0);
  EXPECT_EQ(draw_flow_arrows(black, invalid, 16, 1.f).rgb, black.rgb);
}

TEST(FlowViz, FourPanelFigureIsATwoByTwoGrid) {
  const Image a = make_image(10, 6, 255, 0, 0), b = make_image(10, 6, 0, 255, 0);
  const Image c = make_image(10, 6, 0, 0, 255);
  const Image d = make_image(20, 12, 9, 9, 9);  // another size: resampled to fit
  const Image figure = four_panel_figure(a, b, c, d);
  ASSERT_EQ(figure.width, 20);
  ASSERT_EQ(figure.height, 12);
  EXPECT_EQ(pixel(figure, 0, 0), (Rgb{255, 0, 0}));
  EXPECT_EQ(pixel(figure, 19, 0), (Rgb{0, 255, 0}));
  EXPECT_EQ(pixel(figure, 0, 11), (Rgb{0, 0, 255}));
  EXPECT_EQ(pixel(figure, 19, 11), (Rgb{9, 9, 9}));
  const Image half = blend_images(a, b, 0.5f);
  EXPECT_EQ(pixel(half, 3, 3), (Rgb{128, 128, 0}));  // 127.5 rounds up
}

// Writes the colour coding of a real flow under the build tree for a human to look at,
// and checks what can be checked automatically.
TEST(FlowVizShared, ChairsGroundTruthFigure) {
  VKFLOW_REQUIRE_SHARED("data/chairs/0000000-gt.flo");
  const auto data = vkflow::testing::shared_dir() / "data/chairs";
  auto flow = read_flow(data / "0000000-gt.flo");
  auto frame1 = read_image(data / "0000000-img0.ppm");
  auto frame2 = read_image(data / "0000000-img1.ppm");
  ASSERT_TRUE(flow.ok() && frame1.ok() && frame2.ok());
  Image color = flow_to_color(*flow);
  size_t white_or_black = 0;
  for (size_t i = 0; i < color.rgb.size(); i += 3) {
    const int sum = color.rgb[i] + color.rgb[i + 1] + color.rgb[i + 2];
    white_or_black += sum == 0 || sum == 765;
  }
  // Dense GT with motion almost everywhere: hardly any pure white or black pixel.
  EXPECT_LT(white_or_black, color.rgb.size() / 3 / 100);
  draw_color_wheel_legend(color, 96, Corner::kTopRight);
  const Image overlay = draw_flow_arrows(*frame1, *flow, 24, 1.f, Rgb{255, 255, 0});
  const Image figure = four_panel_figure(*frame1, *frame2, color, overlay);
  EXPECT_EQ(figure.width, 1024);
  EXPECT_EQ(figure.height, 768);
  const auto out_dir = vkflow::testing::binary_dir() / "test_outputs" / "io";
  std::filesystem::create_directories(out_dir);
  ASSERT_TRUE(write_png(out_dir / "chairs_0000000_flow.png", color).ok());
  ASSERT_TRUE(write_png(out_dir / "chairs_0000000_figure.png", figure).ok());
}

}  // namespace
}  // namespace vkflow::io
