#include "vkflow/io/resample.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <string>

namespace vkflow::io {

namespace {

int rounded_side(double side) {
  return std::max(1, static_cast<int>(std::lround(side)));
}

Status check_target(int width, int height) {
  if (width <= 0 || height <= 0 || width > kMaxFlowSide || height > kMaxFlowSide)
    return Error{ErrorCode::kInvalidArgument,
                 "cannot resize to " + std::to_string(width) + "x" + std::to_string(height)};
  return {};
}

}  // namespace

ScaledSize scaled_size(int width, int height, double scale) {
  return {rounded_side(width * scale), rounded_side(height * scale)};
}

ScaledSize size_within(int width, int height, int max_side) {
  const int longer = std::max(width, height);
  if (max_side <= 0 || longer <= max_side) return {width, height};
  return scaled_size(width, height, double(max_side) / longer);
}

Result<Image> resize_image(const Image& image, int width, int height) {
  if (!is_consistent(image)) return Error{ErrorCode::kInvalidArgument, "inconsistent image"};
  if (Status target = check_target(width, height); !target.ok()) return target.error();
  Image out = make_image(width, height);
  const cv::Mat source(image.height, image.width, CV_8UC3, const_cast<uint8_t*>(image.rgb.data()));
  cv::Mat target(height, width, CV_8UC3, out.rgb.data());
  const bool shrinks = width < image.width || height < image.height;
  cv::resize(source, target, target.size(), 0, 0, shrinks ? cv::INTER_AREA : cv::INTER_LINEAR);
  return out;
}

Result<FlowField> resize_flow(const FlowField& flow, int width, int height) {
  if (flow.width <= 0 || flow.height <= 0 ||
      flow.uv.size() != size_t(flow.width) * size_t(flow.height) * 2)
    return Error{ErrorCode::kInvalidArgument, "inconsistent flow field"};
  if (Status target = check_target(width, height); !target.ok()) return target.error();
  FlowField out;
  out.width = width;
  out.height = height;
  out.uv.resize(size_t(width) * height * 2);
  out.valid.assign(size_t(width) * height, 1);
  const cv::Mat source(flow.height, flow.width, CV_32FC2, const_cast<float*>(flow.uv.data()));
  cv::Mat target(height, width, CV_32FC2, out.uv.data());
  cv::resize(source, target, target.size(), 0, 0, cv::INTER_LINEAR);
  const float sx = float(width) / float(flow.width), sy = float(height) / float(flow.height);
  for (size_t i = 0; i < out.uv.size(); i += 2) {
    out.uv[i] *= sx;
    out.uv[i + 1] *= sy;
  }
  return out;
}

}  // namespace vkflow::io
