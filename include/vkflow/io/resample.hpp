// Resizing an input pair for the network and bringing its flow back to the input's size,
// for inputs larger than a device can take (or than a latency budget allows).
#pragma once

#include "vkflow/error.hpp"
#include "vkflow/io/flow_io.hpp"
#include "vkflow/io/image_io.hpp"

namespace vkflow::io {

// The size an image of width × height takes when scaled by `scale` (> 0) or, with
// `max_side` > 0, when its longer side is brought down to max_side (never enlarged).
// Sides are rounded to the nearest integer and at least 1.
struct ScaledSize {
  int width = 0, height = 0;
};
ScaledSize scaled_size(int width, int height, double scale);
ScaledSize size_within(int width, int height, int max_side);

// Area averaging when shrinking (no aliasing), bilinear when enlarging; kInvalidArgument for
// an inconsistent image or a non-positive size.
Result<Image> resize_image(const Image& image, int width, int height);

// The flow of a pair resized to flow.width × flow.height, as a flow of the pair at
// width × height: bilinear resampling at pixel centres, u multiplied by width / flow.width
// and v by height / flow.height. Every output pixel is valid.
Result<FlowField> resize_flow(const FlowField& flow, int width, int height);

}  // namespace vkflow::io
