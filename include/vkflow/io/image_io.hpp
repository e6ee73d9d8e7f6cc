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

// PNG, JPEG, PPM/PGM and whatever else OpenCV decodes. Gray and alpha images become RGB
// (alpha dropped), 16-bit samples become 8-bit (x / 257, rounded). Missing file: kIo; not
// an image: kFormat; float or other sample types: kUnsupported.
Result<Image> decode_image(std::span<const uint8_t> bytes, std::string_view name = "<memory>");
Result<Image> read_image(const std::filesystem::path& path);

// kInvalidArgument for an inconsistent image, kIo when the file cannot be written.
Status write_png(const std::filesystem::path& path, const Image& image);

}  // namespace vkflow::io
