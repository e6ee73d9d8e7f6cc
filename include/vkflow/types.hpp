// Vocabulary shared by the public API and the layers under it: the two RAFT architectures, how
// the correlation is computed, how inputs are padded, and the smallest input. One definition
// each, so no layer translates them.
#pragma once

#include <cstddef>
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
// How values are stored on the device between kernels (arithmetic is fp32 either way): kFp16
// keeps the correlation volume pyramid and the encoders' intermediate activations as 16-bit
// floats where they are read as texels, on a device with 16-bit storage
// (storageBuffer16BitAccess); the encoders' outputs, the update block and the weights stay fp32.
enum class Precision { kFp32, kFp16 };
// How an input image's bytes are laid out. Every format is converted to RGB on the device
// (shaders/prepare_input.comp) and then normalised as RAFT does, 2 * (x / 255) - 1:
//   kRgb8, kBgr8  interleaved 8-bit, 3 bytes a pixel;
//   kGray8        1 byte a pixel, the value used for R, G and B;
//   kRgb16,       native-endian uint16, interleaved (6 bytes a pixel; kBgr16 blue first)
//   kBgr16,       or gray (2 bytes a pixel), rows an even number of bytes apart: a value
//   kGray16       v becomes v / 257 in the 8-bit range (65535 -> 255), computed as q + r / 257
//                 with q, r = divmod(v, 257), so v = n * 257 gives exactly the 8-bit result n;
//   kNv12         a Y plane of `height` rows, then the interleaved U, V plane of height / 2
//                 rows (one U, V pair for each 2x2 block of pixels), both `row_stride` apart;
//                 BT.601 limited range (the matrix is in prepare_input.comp). Width and height
//                 must be even.
// The values are fixed: the shader and the C API (VKFLOW_PIXEL_*) use the same numbers.
enum class PixelFormat : int {
  kRgb8 = 0,
  kBgr8 = 1,
  kGray8 = 2,
  kRgb16 = 3,
  kGray16 = 4,
  kNv12 = 5,
  kBgr16 = 6
};

// The names the weights' metadata and the command line use: "large" / "small" and
// "auto" / "volume" / "onthefly", "fp32" / "fp16".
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

inline const char* to_string(Precision precision) {
  return precision == Precision::kFp16 ? "fp16" : "fp32";
}
inline std::optional<Precision> parse_precision(std::string_view name) {
  for (Precision p : {Precision::kFp32, Precision::kFp16})
    if (name == to_string(p)) return p;
  return std::nullopt;
}

inline const char* to_string(PixelFormat format) {
  switch (format) {
    case PixelFormat::kRgb8:
      return "rgb8";
    case PixelFormat::kBgr8:
      return "bgr8";
    case PixelFormat::kGray8:
      return "gray8";
    case PixelFormat::kRgb16:
      return "rgb16";
    case PixelFormat::kGray16:
      return "gray16";
    case PixelFormat::kNv12:
      return "nv12";
    case PixelFormat::kBgr16:
      return "bgr16";
  }
  return "?";
}
inline bool is_known(PixelFormat format) {
  return int(format) >= int(PixelFormat::kRgb8) && int(format) <= int(PixelFormat::kBgr16);
}
// The bytes of one row of pixels (for kNv12: of a Y row, and of a U, V row).
inline size_t row_bytes(PixelFormat format, int width) {
  switch (format) {
    case PixelFormat::kRgb8:
    case PixelFormat::kBgr8:
      return size_t(width) * 3;
    case PixelFormat::kRgb16:
    case PixelFormat::kBgr16:
      return size_t(width) * 6;
    case PixelFormat::kGray16:
      return size_t(width) * 2;
    case PixelFormat::kGray8:
    case PixelFormat::kNv12:
      return size_t(width);
  }
  return 0;
}
// The rows of bytes an image has: `height`, and for kNv12 height / 2 more (the U, V plane).
inline size_t byte_rows(PixelFormat format, int height) {
  return format == PixelFormat::kNv12 ? size_t(height) + size_t(height) / 2 : size_t(height);
}

// The layout check every estimate makes (kInvalidArgument): a known format, even sizes for
// kNv12, a row stride (0 = row_bytes) that holds a row, and an even one for 16-bit formats.
inline Status check_image_layout(PixelFormat format, int width, int height, size_t row_stride) {
  const auto fail_with = [](std::string message) {
    return Error{ErrorCode::kInvalidArgument, std::move(message)};
  };
  if (!is_known(format)) return fail_with("unknown pixel format " + std::to_string(int(format)));
  if (format == PixelFormat::kNv12 && (width % 2 != 0 || height % 2 != 0))
    return fail_with("an nv12 image needs an even width and height; this one is " +
                     std::to_string(width) + "x" + std::to_string(height));
  const size_t row = row_bytes(format, width);
  if (row_stride != 0 && row_stride < row)
    return fail_with("image row stride is " + std::to_string(row_stride) + " bytes; a " +
                     std::to_string(width) + "-pixel " + to_string(format) + " row needs " +
                     std::to_string(row));
  if ((format == PixelFormat::kRgb16 || format == PixelFormat::kBgr16 ||
       format == PixelFormat::kGray16) &&
      row_stride % 2 != 0)
    return fail_with("a 16-bit image's row stride must be even (whole uint16 values); it is " +
                     std::to_string(row_stride));
  return {};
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
