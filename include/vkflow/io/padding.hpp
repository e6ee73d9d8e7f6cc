// Padding to a multiple of the network stride, and cropping the result back.
#pragma once

#include "vkflow/io/flow_io.hpp"
#include "vkflow/io/image_io.hpp"

namespace vkflow::host {

struct Padding {
  int top = 0, bottom = 0, left = 0, right = 0;
  bool operator==(const Padding&) const = default;
};

// Padding that makes h × w a multiple of `multiple` (values below 1 act as 1), like the
// RAFT authors' InputPadder: pad = (((n / m) + 1) * m − n) % m per axis, centred with the
// odd pixel at the bottom / right. KITTI mode puts all vertical padding at the bottom
// (horizontal stays centred). Non-positive sizes get no padding.
Padding compute_padding(int height, int width, int multiple, bool kitti_bottom_only);

// Pads by edge replication. kInvalidArgument for an inconsistent image or negative padding.
Result<Image> pad_image(const Image& image, const Padding& padding);

// Removes the padding from a padded flow field (values unchanged). kInvalidArgument when the
// padding leaves nothing or the field is inconsistent.
Result<FlowField> crop_flow(const FlowField& padded, const Padding& padding);

}  // namespace vkflow::host
