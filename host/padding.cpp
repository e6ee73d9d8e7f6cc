#include "vkflow/io/padding.hpp"

#include <algorithm>
#include <cstring>
#include <string>

namespace vkflow::host {
namespace {

int pad_amount(int size, int multiple) {
  return (((size / multiple) + 1) * multiple - size) % multiple;
}

bool is_non_negative(const Padding& p) {
  return p.top >= 0 && p.bottom >= 0 && p.left >= 0 && p.right >= 0;
}

}  // namespace

Padding compute_padding(int height, int width, int multiple, bool kitti_bottom_only) {
  multiple = std::max(multiple, 1);
  if (height <= 0 || width <= 0) return {};
  const int pad_height = pad_amount(height, multiple);
  const int pad_width = pad_amount(width, multiple);
  Padding padding;
  padding.left = pad_width / 2;
  padding.right = pad_width - pad_width / 2;
  if (kitti_bottom_only) {
    padding.top = 0;
    padding.bottom = pad_height;
  } else {
    padding.top = pad_height / 2;
    padding.bottom = pad_height - pad_height / 2;
  }
  return padding;
}

Result<Image> pad_image(const Image& image, const Padding& padding) {
  if (!is_consistent(image) || !is_non_negative(padding)) {
    return Error{ErrorCode::kInvalidArgument, "pad_image: inconsistent image or negative padding"};
  }
  return capture([&] {
    Image out = make_image(image.width + padding.left + padding.right,
                           image.height + padding.top + padding.bottom);
    for (int y = 0; y < out.height; ++y) {
      const int source_y = std::clamp(y - padding.top, 0, image.height - 1);
      for (int x = 0; x < out.width; ++x) {
        const int source_x = std::clamp(x - padding.left, 0, image.width - 1);
        std::memcpy(&out.rgb[(static_cast<size_t>(y) * out.width + x) * 3],
                    &image.rgb[(static_cast<size_t>(source_y) * image.width + source_x) * 3], 3);
      }
    }
    return out;
  });
}

Result<FlowField> crop_flow(const FlowField& padded, const Padding& padding) {
  if (!is_consistent(padded) || !is_non_negative(padding)) {
    return Error{ErrorCode::kInvalidArgument, "crop_flow: inconsistent flow or negative padding"};
  }
  const int width = padded.width - padding.left - padding.right;
  const int height = padded.height - padding.top - padding.bottom;
  if (width <= 0 || height <= 0) {
    return Error{ErrorCode::kInvalidArgument, "crop_flow: padding removes all of a " +
                                                  std::to_string(padded.width) + "x" +
                                                  std::to_string(padded.height) + " field"};
  }
  return capture([&] {
    FlowField out = make_flow_field(width, height);
    for (int y = 0; y < height; ++y) {
      const size_t source_row = static_cast<size_t>(y + padding.top) * padded.width + padding.left;
      const size_t target_row = static_cast<size_t>(y) * width;
      std::copy_n(padded.uv.begin() + 2 * source_row, 2 * width, out.uv.begin() + 2 * target_row);
      std::copy_n(padded.valid.begin() + source_row, width, out.valid.begin() + target_row);
    }
    return out;
  });
}

}  // namespace vkflow::host
