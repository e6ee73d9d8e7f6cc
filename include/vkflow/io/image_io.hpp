// 8-bit RGB images decoded and encoded with OpenCV.
#pragma once

#include <cstdint>
#include <filesystem>
#include <span>
#include <string_view>
#include <vector>

#include "vkflow/error.hpp"

namespace vkflow::io {

struct Image {
  int width = 0, height = 0;
  std::vector<uint8_t> rgb;  // interleaved RGB, tightly packed, row-major
};

// A width × height image filled with one colour.
Image make_image(int width, int height, uint8_t r = 0, uint8_t g = 0, uint8_t b = 0);
// True when rgb matches width × height × 3 (and the sizes are positive).
bool is_consistent(const Image& image);

// Default cap on an image's pixel count, the same as the KITTI flow reader's (2^26, 67 M:
// twice an 8K frame), so a small compressed file cannot make the decoder allocate gigabytes.
inline constexpr int64_t kMaxImagePixels = int64_t{1} << 26;

// PNG, JPEG, PBM/PGM/PPM, BMP and TIFF, decoded with OpenCV. The size is read from the
// file's header and checked against `max_pixels` before decoding (kTooLarge above it, naming
// the size and the cap); other formats (WebP, JPEG 2000, PAM, ...) are kUnsupported, since their
// size is not known before decoding. Gray and alpha images become RGB (alpha dropped), 16-bit
// samples become 8-bit (x / 257, rounded). Missing file: kIo; not an image or a malformed header:
// kFormat; float or other sample types: kUnsupported.
Result<Image> decode_image(std::span<const uint8_t> bytes, std::string_view name = "<memory>",
                           int64_t max_pixels = kMaxImagePixels);
Result<Image> read_image(const std::filesystem::path& path, int64_t max_pixels = kMaxImagePixels);

// kInvalidArgument for an inconsistent image; otherwise as write_file_bytes (file_bytes.hpp):
// written to a temporary file and renamed, symlinks refused, kIo with the OS reason.
Status write_png(const std::filesystem::path& path, const Image& image);

}  // namespace vkflow::io
