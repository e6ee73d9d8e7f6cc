#include "vkflow/io/image_io.hpp"

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <cctype>
#include <cstring>
#include <optional>
#include <string>

#include "vkflow/io/file_bytes.hpp"

namespace vkflow::io {
namespace {

using namespace std::string_view_literals;

// --- image sizes from the header, before any decoding --------------------------------------
// Compressed data cannot bound the decoded size (a 1 MB PNG can claim 20000x20000), so the
// size is read from the header and checked against the cap before the decoder allocates.

struct ImageSize {
  int64_t width = 0, height = 0;
};

uint32_t load_be16(const uint8_t* p) {
  return uint32_t{p[0]} << 8 | uint32_t{p[1]};
}
uint32_t load_be32(const uint8_t* p) {
  return load_be16(p) << 16 | load_be16(p + 2);
}
uint32_t load_le16(const uint8_t* p) {
  return uint32_t{p[1]} << 8 | uint32_t{p[0]};
}
uint32_t load_le32(const uint8_t* p) {
  return load_le16(p + 2) << 16 | load_le16(p);
}

bool starts_with(std::span<const uint8_t> bytes, std::string_view prefix) {
  return bytes.size() >= prefix.size() &&
         std::memcmp(bytes.data(), prefix.data(), prefix.size()) == 0;
}

// PNG: the IHDR chunk, which the format requires first.
std::optional<ImageSize> png_size(std::span<const uint8_t> bytes) {
  if (bytes.size() < 24 || std::memcmp(bytes.data() + 12, "IHDR", 4) != 0) return std::nullopt;
  return ImageSize{load_be32(bytes.data() + 16), load_be32(bytes.data() + 20)};
}

// JPEG: walks the marker segments up to the first start-of-frame (SOF0..SOF15 without DHT,
// JPG and DAC), which holds the height and width.
std::optional<ImageSize> jpeg_size(std::span<const uint8_t> bytes) {
  size_t at = 2;  // after SOI
  while (at + 4 <= bytes.size()) {
    if (bytes[at] != 0xFF) return std::nullopt;
    const uint8_t marker = bytes[at + 1];
    if (marker == 0xFF) {  // fill byte
      ++at;
      continue;
    }
    if (marker == 0x01 || (marker >= 0xD0 && marker <= 0xD7)) {  // no length field
      at += 2;
      continue;
    }
    if (marker == 0xD9 || marker == 0xDA) return std::nullopt;  // EOI or scan before a frame
    const size_t length = load_be16(bytes.data() + at + 2);
    if (length < 2) return std::nullopt;
    const bool is_frame =
        marker >= 0xC0 && marker <= 0xCF && marker != 0xC4 && marker != 0xC8 && marker != 0xCC;
    if (is_frame) {
      if (length < 7 || at + 9 > bytes.size()) return std::nullopt;
      return ImageSize{load_be16(bytes.data() + at + 7), load_be16(bytes.data() + at + 5)};
    }
    at += 2 + length;
  }
  return std::nullopt;
}

// PBM/PGM/PPM (P1..P6): magic, then width and height as decimal tokens, with # comments.
std::optional<ImageSize> pnm_size(std::span<const uint8_t> bytes) {
  size_t at = 2;
  auto next_number = [&]() -> std::optional<int64_t> {
    while (at < bytes.size()) {
      if (bytes[at] == '#') {
        while (at < bytes.size() && bytes[at] != '\n' && bytes[at] != '\r') ++at;
      } else if (std::isspace(bytes[at])) {
        ++at;
      } else {
        break;
      }
    }
    int64_t value = 0;
    size_t digits = 0;
    while (at < bytes.size() && std::isdigit(bytes[at]) && digits < 12) {
      value = value * 10 + (bytes[at++] - '0');
      ++digits;
    }
    if (digits == 0 || (at < bytes.size() && std::isdigit(bytes[at]))) return std::nullopt;
    return value;
  };
  const auto width = next_number();
  const auto height = width ? next_number() : std::nullopt;
  if (!height) return std::nullopt;
  return ImageSize{*width, *height};
}

// BMP: BITMAPCOREHEADER (16-bit sides) or a later info header (32-bit, height negative for
// top-down rows).
std::optional<ImageSize> bmp_size(std::span<const uint8_t> bytes) {
  if (bytes.size() < 26) return std::nullopt;
  const uint32_t header_size = load_le32(bytes.data() + 14);
  if (header_size == 12)
    return ImageSize{load_le16(bytes.data() + 18), load_le16(bytes.data() + 20)};
  const auto width = static_cast<int32_t>(load_le32(bytes.data() + 18));
  const auto height = static_cast<int32_t>(load_le32(bytes.data() + 22));
  return ImageSize{width, height == INT32_MIN ? int64_t{1} << 31 : std::abs(int64_t{height})};
}

// TIFF: ImageWidth (256) and ImageLength (257) from the first image file directory, SHORT or
// LONG, in the file's byte order. (OpenCV decodes the first page.)
std::optional<ImageSize> tiff_size(std::span<const uint8_t> bytes) {
  if (bytes.size() < 8) return std::nullopt;
  const bool little = bytes[0] == 'I';
  const auto u16 = [&](size_t at) {
    return little ? load_le16(&bytes[at]) : load_be16(&bytes[at]);
  };
  const auto u32 = [&](size_t at) {
    return little ? load_le32(&bytes[at]) : load_be32(&bytes[at]);
  };
  const size_t directory = u32(4);
  if (directory > bytes.size() || bytes.size() - directory < 2) return std::nullopt;
  const size_t entries = u16(directory);
  if ((bytes.size() - directory - 2) / 12 < entries) return std::nullopt;
  int64_t width = -1, height = -1;
  for (size_t i = 0; i < entries; ++i) {
    const size_t entry = directory + 2 + 12 * i;
    const uint32_t tag = u16(entry), type = u16(entry + 2), count = u32(entry + 4);
    if ((tag != 256 && tag != 257) || count != 1) continue;
    int64_t value = -1;
    if (type == 3) value = u16(entry + 8);  // SHORT, left-justified in the value field
    if (type == 4) value = u32(entry + 8);  // LONG
    (tag == 256 ? width : height) = value;
  }
  if (width < 0 || height < 0) return std::nullopt;
  return ImageSize{width, height};
}

// The format's name, and its header's size when the header is whole; kFormat when the bytes
// are no image vkflow reads, kUnsupported for an image format whose size is not read here
// (such a file cannot be decoded safely).
Result<ImageSize> header_size(std::span<const uint8_t> bytes, const std::string& label) {
  const std::string supported = " (vkflow reads PNG, JPEG, PBM/PGM/PPM, BMP and TIFF)";
  std::optional<ImageSize> size;
  const char* format = nullptr;
  if (starts_with(bytes, "\x89PNG\r\n\x1a\n")) {
    format = "PNG";
    size = png_size(bytes);
  } else if (starts_with(bytes, "\xFF\xD8\xFF")) {
    format = "JPEG";
    size = jpeg_size(bytes);
  } else if (bytes.size() >= 3 && bytes[0] == 'P' && bytes[1] >= '1' && bytes[1] <= '6' &&
             std::isspace(bytes[2])) {
    format = "PNM";
    size = pnm_size(bytes);
  } else if (starts_with(bytes, "BM")) {
    format = "BMP";
    size = bmp_size(bytes);
  } else if (starts_with(bytes, "II*\0"sv) || starts_with(bytes, "MM\0*"sv)) {
    format = "TIFF";
    size = tiff_size(bytes);
  } else if ((starts_with(bytes, "RIFF") && bytes.size() >= 12 &&
              std::memcmp(bytes.data() + 8, "WEBP", 4) == 0) ||
             starts_with(bytes, "\0\0\0\x0cjP"sv) || starts_with(bytes, "P7")) {
    return Error{ErrorCode::kUnsupported, label + ": image format not supported" + supported};
  } else {
    return Error{ErrorCode::kFormat, label + ": not a decodable image" + supported};
  }
  if (!size)
    return Error{ErrorCode::kFormat,
                 label + ": truncated or malformed " + format + " header (no image size)"};
  if (size->width <= 0 || size->height <= 0)
    return Error{ErrorCode::kFormat, label + ": " + format + " header gives the size " +
                                         std::to_string(size->width) + "x" +
                                         std::to_string(size->height)};
  return *size;
}

Status check_pixel_count(int64_t width, int64_t height, int64_t max_pixels,
                         const std::string& label) {
  if (width > max_pixels / height)  // width * height > max_pixels, without overflow
    return Error{ErrorCode::kTooLarge,
                 label + ": image of " + std::to_string(width) + "x" + std::to_string(height) +
                     " = " + std::to_string(width * height) + " pixels is above the limit of " +
                     std::to_string(max_pixels) + " pixels (max_pixels raises it)"};
  return {};
}

}  // namespace

Image make_image(int width, int height, uint8_t r, uint8_t g, uint8_t b) {
  Image image;
  image.width = width;
  image.height = height;
  const size_t pixels = static_cast<size_t>(std::max(width, 0)) * std::max(height, 0);
  image.rgb.resize(pixels * 3);
  for (size_t i = 0; i < pixels; ++i) {
    image.rgb[3 * i] = r;
    image.rgb[3 * i + 1] = g;
    image.rgb[3 * i + 2] = b;
  }
  return image;
}

bool is_consistent(const Image& image) {
  return image.width > 0 && image.height > 0 &&
         image.rgb.size() == static_cast<size_t>(image.width) * image.height * 3;
}

Result<Image> decode_image(std::span<const uint8_t> bytes, std::string_view name,
                           int64_t max_pixels) {
  const std::string label(name);
  if (bytes.empty()) return Error{ErrorCode::kFormat, label + ": empty file, not an image"};
  if (max_pixels <= 0) return Error{ErrorCode::kInvalidArgument, "max_pixels must be positive"};
  const auto size = header_size(bytes, label);
  if (!size) return size.error();
  if (auto count = check_pixel_count(size->width, size->height, max_pixels, label); !count)
    return count.error();
  cv::Mat decoded;
  try {
    // imdecode does not modify its input; the Mat header just cannot take a const pointer.
    const cv::Mat encoded(1, static_cast<int>(bytes.size()), CV_8U,
                          const_cast<uint8_t*>(bytes.data()));
    decoded = cv::imdecode(encoded, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    return Error{ErrorCode::kFormat, label + ": cannot decode image: " + e.what()};
  }
  if (decoded.empty()) return Error{ErrorCode::kFormat, label + ": not a decodable image"};
  // The decoder's own idea of the size is checked as well, in case it differs from the header.
  if (auto count = check_pixel_count(decoded.cols, decoded.rows, max_pixels, label); !count)
    return count.error();

  return capture([&]() -> Image {
    cv::Mat eight_bit;
    switch (decoded.depth()) {
      case CV_8U:
        eight_bit = decoded;
        break;
      case CV_16U:
        decoded.convertTo(eight_bit, CV_8U, 1.0 / 257.0);  // 65535 -> 255, rounds
        break;
      default:
        fail(ErrorCode::kUnsupported,
             label + ": unsupported sample type (only 8- and 16-bit integer images)");
    }
    cv::Mat rgb;
    switch (eight_bit.channels()) {
      case 1:
        cv::cvtColor(eight_bit, rgb, cv::COLOR_GRAY2RGB);
        break;
      case 2: {  // gray + alpha: keep the gray plane
        cv::Mat gray;
        cv::extractChannel(eight_bit, gray, 0);
        cv::cvtColor(gray, rgb, cv::COLOR_GRAY2RGB);
        break;
      }
      case 3:
        cv::cvtColor(eight_bit, rgb, cv::COLOR_BGR2RGB);
        break;
      case 4:
        cv::cvtColor(eight_bit, rgb, cv::COLOR_BGRA2RGB);
        break;
      default:
        fail(ErrorCode::kFormat,
             label + ": unsupported channel count " + std::to_string(eight_bit.channels()));
    }
    Image image = make_image(rgb.cols, rgb.rows);
    const size_t row_bytes = static_cast<size_t>(rgb.cols) * 3;
    for (int y = 0; y < rgb.rows; ++y) {
      std::memcpy(image.rgb.data() + y * row_bytes, rgb.ptr<uint8_t>(y), row_bytes);
    }
    return image;
  });
}

Result<Image> read_image(const std::filesystem::path& path, int64_t max_pixels) {
  auto bytes = read_file_bytes(path);
  if (!bytes) return bytes.error();
  return decode_image(*bytes, path.string(), max_pixels);
}

Status write_png(const std::filesystem::path& path, const Image& image) {
  if (!is_consistent(image)) {
    return Error{ErrorCode::kInvalidArgument,
                 "cannot write " + path.string() + ": image buffer does not match " +
                     std::to_string(image.width) + "x" + std::to_string(image.height)};
  }
  auto png = capture([&] {
    // OpenCV wants BGR; wrap our buffer (read-only use) and convert.
    const cv::Mat rgb(image.height, image.width, CV_8UC3, const_cast<uint8_t*>(image.rgb.data()));
    cv::Mat bgr;
    cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
    std::vector<uint8_t> encoded;
    if (!cv::imencode(".png", bgr, encoded)) fail(ErrorCode::kInternal, "PNG encoding failed");
    return encoded;
  });
  if (!png) return png.error();
  return write_file_bytes(path, *png);
}

}  // namespace vkflow::io
