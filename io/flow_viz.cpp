#include "vkflow/io/flow_viz.hpp"

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <numbers>

namespace vkflow::io {
namespace {

constexpr double kDimOutOfRange = 0.75;

// Wraps an Image as a cv::Mat header (no copy); the image must be consistent.
cv::Mat as_mat(Image& image) {
  return cv::Mat(image.height, image.width, CV_8UC3, image.rgb.data());
}
cv::Mat as_const_mat(const Image& image) {
  return cv::Mat(image.height, image.width, CV_8UC3, const_cast<uint8_t*>(image.rgb.data()));
}

Image resized_to(const Image& image, int width, int height) {
  if (!is_consistent(image)) return make_image(width, height);
  if (image.width == width && image.height == height) return image;
  Image out = make_image(width, height);
  cv::Mat target = as_mat(out);
  cv::resize(as_const_mat(image), target, target.size(), 0, 0, cv::INTER_AREA);
  return out;
}

void set_pixel(Image& image, int x, int y, Rgb color) {
  uint8_t* p = image.rgb.data() + (static_cast<size_t>(y) * image.width + x) * 3;
  p[0] = color.r;
  p[1] = color.g;
  p[2] = color.b;
}

std::array<Rgb, kColorWheelSize> build_color_wheel() {
  // Segment lengths in wheel order; within a segment one channel ramps by floor(255·i/n).
  constexpr int kRY = 15, kYG = 6, kGC = 4, kCB = 11, kBM = 13, kMR = 6;
  std::array<Rgb, kColorWheelSize> wheel{};
  int k = 0;
  auto ramp = [](int i, int n) { return static_cast<uint8_t>(255 * i / n); };
  for (int i = 0; i < kRY; ++i) wheel[k++] = {255, ramp(i, kRY), 0};
  for (int i = 0; i < kYG; ++i) wheel[k++] = {static_cast<uint8_t>(255 - ramp(i, kYG)), 255, 0};
  for (int i = 0; i < kGC; ++i) wheel[k++] = {0, 255, ramp(i, kGC)};
  for (int i = 0; i < kCB; ++i) wheel[k++] = {0, static_cast<uint8_t>(255 - ramp(i, kCB)), 255};
  for (int i = 0; i < kBM; ++i) wheel[k++] = {ramp(i, kBM), 0, 255};
  for (int i = 0; i < kMR; ++i) wheel[k++] = {255, 0, static_cast<uint8_t>(255 - ramp(i, kMR))};
  return wheel;
}

}  // namespace

const std::array<Rgb, kColorWheelSize>& color_wheel() {
  static const std::array<Rgb, kColorWheelSize> wheel = build_color_wheel();
  return wheel;
}

Rgb flow_color(float normalized_u, float normalized_v) {
  if (!std::isfinite(normalized_u) || !std::isfinite(normalized_v)) return {};
  const auto& wheel = color_wheel();
  const double u = normalized_u, v = normalized_v;
  const double radius = std::sqrt(u * u + v * v);
  const double angle = std::atan2(-v, -u) / std::numbers::pi;  // in [-1, 1]
  const double position = (angle + 1.0) / 2.0 * (kColorWheelSize - 1);
  const int k0 = std::clamp(static_cast<int>(std::floor(position)), 0, kColorWheelSize - 1);
  const int k1 = k0 + 1 == kColorWheelSize ? 0 : k0 + 1;
  const double f = position - k0;
  auto channel = [&](uint8_t c0, uint8_t c1) {
    double c = (1.0 - f) * c0 + f * c1;  // on the 0..255 scale
    // Inside the unit circle, desaturate towards white; outside, dim.
    c = radius <= 1.0 ? 255.0 - radius * (255.0 - c) : c * kDimOutOfRange;
    return static_cast<uint8_t>(std::clamp(std::floor(c), 0.0, 255.0));
  };
  return {channel(wheel[k0].r, wheel[k1].r), channel(wheel[k0].g, wheel[k1].g),
          channel(wheel[k0].b, wheel[k1].b)};
}

float max_flow_radius(const FlowField& flow) {
  if (!is_consistent(flow)) return 0.f;
  float max_radius = 0.f;
  for (size_t i = 0; i < flow.valid.size(); ++i) {
    if (!flow.valid[i]) continue;
    const float radius = std::hypot(flow.uv[2 * i], flow.uv[2 * i + 1]);
    if (std::isfinite(radius)) max_radius = std::max(max_radius, radius);
  }
  return max_radius;
}

Image flow_to_color(const FlowField& flow, std::optional<float> max_radius) {
  Image image = make_image(std::max(flow.width, 0), std::max(flow.height, 0));
  if (!is_consistent(flow)) return image;
  float scale_radius = max_radius && *max_radius > 0.f ? *max_radius : max_flow_radius(flow);
  if (!(scale_radius > 0.f)) scale_radius = 1.f;  // all-zero flow: everything white
  for (int y = 0; y < flow.height; ++y) {
    for (int x = 0; x < flow.width; ++x) {
      const size_t i = static_cast<size_t>(y) * flow.width + x;
      if (!flow.valid[i]) continue;  // stays black
      set_pixel(image, x, y,
                flow_color(flow.uv[2 * i] / scale_radius, flow.uv[2 * i + 1] / scale_radius));
    }
  }
  return image;
}

void draw_color_wheel_legend(Image& image, int size, Corner corner) {
  if (!is_consistent(image)) return;
  const int margin = std::max(2, size / 16);
  size = std::min(size, std::min(image.width, image.height) - 2 * margin);
  if (size < 8) return;  // too small to read
  const bool left = corner == Corner::kTopLeft || corner == Corner::kBottomLeft;
  const bool top = corner == Corner::kTopLeft || corner == Corner::kTopRight;
  const int x0 = left ? margin : image.width - margin - size;
  const int y0 = top ? margin : image.height - margin - size;
  const double half = size / 2.0;
  for (int y = 0; y < size; ++y) {
    for (int x = 0; x < size; ++x) {
      const double dx = (x + 0.5 - half) / half, dy = (y + 0.5 - half) / half;
      if (dx * dx + dy * dy > 1.0) continue;
      set_pixel(image, x0 + x, y0 + y, flow_color(static_cast<float>(dx), static_cast<float>(dy)));
    }
  }
  // A thin dark rim so the white centre stands out on bright frames.
  cv::Mat mat = as_mat(image);
  cv::circle(mat, cv::Point(x0 + size / 2, y0 + size / 2), size / 2, cv::Scalar(40, 40, 40), 1,
             cv::LINE_AA);
}

Image draw_flow_arrows(const Image& frame, const FlowField& flow, int spacing, float scale,
                       Rgb color) {
  Image out = frame;
  if (!is_consistent(frame) || !is_consistent(flow)) return out;
  spacing = std::max(spacing, 1);
  const double sx = static_cast<double>(frame.width) / flow.width;
  const double sy = static_cast<double>(frame.height) / flow.height;
  cv::Mat mat = as_mat(out);
  const cv::Scalar line_color(color.r, color.g, color.b);  // our buffer is RGB
  for (int y = spacing / 2; y < flow.height; y += spacing) {
    for (int x = spacing / 2; x < flow.width; x += spacing) {
      const size_t i = static_cast<size_t>(y) * flow.width + x;
      const float u = flow.uv[2 * i], v = flow.uv[2 * i + 1];
      if (!flow.valid[i] || !std::isfinite(u) || !std::isfinite(v)) continue;
      const cv::Point2d start((x + 0.5) * sx, (y + 0.5) * sy);
      const cv::Point2d end = start + cv::Point2d(u * scale * sx, v * scale * sy);
      const double length = cv::norm(end - start);
      if (length < 1.0) {
        cv::circle(mat, start, 1, line_color, -1, cv::LINE_AA);  // a dot for ~zero flow
        continue;
      }
      if (length > 4.0 * (frame.width + frame.height)) continue;  // absurd; skip
      // Fixed-size heads: tipLength is relative, so scale it by the inverse length.
      const double tip = std::min(0.4, 4.0 / length);
      cv::arrowedLine(mat, start, end, line_color, 1, cv::LINE_AA, 0, tip);
    }
  }
  return out;
}

Image blend_images(const Image& base, const Image& top, float top_weight) {
  if (!is_consistent(base)) return base;
  const Image resized_top = resized_to(top, base.width, base.height);
  Image out = make_image(base.width, base.height);
  const float w = std::clamp(top_weight, 0.f, 1.f);
  for (size_t i = 0; i < out.rgb.size(); ++i) {
    out.rgb[i] =
        static_cast<uint8_t>(std::lround((1.f - w) * base.rgb[i] + w * resized_top.rgb[i]));
  }
  return out;
}

Image four_panel_figure(const Image& frame1, const Image& frame2, const Image& flow_color_image,
                        const Image& overlay) {
  const Image* reference = nullptr;
  for (const Image* panel : {&frame1, &frame2, &flow_color_image, &overlay}) {
    if (is_consistent(*panel)) {
      reference = panel;
      break;
    }
  }
  if (!reference) return {};
  const int w = reference->width, h = reference->height;
  Image figure = make_image(2 * w, 2 * h);
  cv::Mat canvas = as_mat(figure);
  const Image* panels[4] = {&frame1, &frame2, &flow_color_image, &overlay};
  for (int k = 0; k < 4; ++k) {
    const Image panel = resized_to(*panels[k], w, h);
    as_const_mat(panel).copyTo(canvas(cv::Rect((k % 2) * w, (k / 2) * h, w, h)));
  }
  return figure;
}

}  // namespace vkflow::io
