// Vocabulary shared by the public API and the layers under it: the two RAFT architectures, how
// the correlation is computed, how inputs are padded, and the smallest input. One definition
// each, so no layer translates them.
#pragma once

#include <optional>
#include <string>
#include <string_view>

#include "vkflow/error.hpp"

namespace vkflow {

enum class Architecture { kLarge, kSmall };
// kVolume: the all-pairs correlation pyramid, computed once per frame (memory quadratic in the
// pixel count); kOnTheFly: each lookup computes its dot products (memory linear); kAuto: the
// volume where it fits the device.
enum class CorrelationMode { kAuto, kVolume, kOnTheFly };
// Padding to a multiple of 8 by edge replication: centred, or (KITTI evaluation) all rows at
// the bottom.
enum class PaddingMode { kCentered, kKittiBottom };
enum class PixelFormat { kRgb8, kBgr8 };

// The names the weights' metadata and the command line use: "large" / "small" and
// "auto" / "volume" / "onthefly".
inline const char* to_string(Architecture architecture) {
  return architecture == Architecture::kLarge ? "large" : "small";
}
inline std::optional<Architecture> parse_architecture(std::string_view name) {
  for (Architecture a : {Architecture::kLarge, Architecture::kSmall})
    if (name == to_string(a)) return a;
  return std::nullopt;
}
inline const char* to_string(CorrelationMode mode) {
  switch (mode) {
    case CorrelationMode::kAuto:
      return "auto";
    case CorrelationMode::kVolume:
      return "volume";
    case CorrelationMode::kOnTheFly:
      return "onthefly";
  }
  return "?";
}
inline std::optional<CorrelationMode> parse_correlation(std::string_view name) {
  for (CorrelationMode m :
       {CorrelationMode::kAuto, CorrelationMode::kVolume, CorrelationMode::kOnTheFly})
    if (name == to_string(m)) return m;
  return std::nullopt;
}

// The smallest width and height an input image may have: below it RAFT's correlation pyramid
// reaches a 1-pixel level. Session::estimate* refuse smaller images (kInvalidArgument).
inline constexpr int kMinImageSide = 128;

// The size check every estimate makes; callers may run it early (before opening a device).
inline Status check_image_size(int width, int height) {
  if (width >= kMinImageSide && height >= kMinImageSide) return {};
  const std::string side = std::to_string(kMinImageSide);
  return Error{ErrorCode::kInvalidArgument, "image is " + std::to_string(width) + "x" +
                                                std::to_string(height) + "; RAFT needs at least " +
                                                side + "x" + side +
                                                " (smaller inputs make a 1-pixel pyramid level)"};
}

}  // namespace vkflow
