// Parameter checks shared by the camera models (internal to io/).
#pragma once

#include <algorithm>
#include <cmath>
#include <initializer_list>
#include <string>

#include "vkflow/error.hpp"

namespace vkflow::io {

inline bool all_finite(std::initializer_list<double> values) {
  return std::all_of(values.begin(), values.end(), [](double v) { return std::isfinite(v); });
}

// kInvalidArgument from `camera` ("MEI camera") about `problem`.
inline Error camera_error(const char* camera, const std::string& problem) {
  return Error{ErrorCode::kInvalidArgument, std::string(camera) + ": " + problem};
}

// Checked first, so that a resize to a bad size is reported as such (not as the focal length
// or polynomial it scales to zero).
inline Status check_camera_size(const char* camera, int width, int height) {
  if (width > 0 && height > 0) return {};
  return camera_error(camera,
                      "non-positive size " + std::to_string(width) + "x" + std::to_string(height));
}

}  // namespace vkflow::io
