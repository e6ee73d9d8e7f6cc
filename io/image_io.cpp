#include "vkflow/io/image_io.hpp"

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <cstring>
#include <string>

#include "vkflow/io/file_bytes.hpp"

namespace vkflow::io {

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

Result<Image> decode_image(std::span<const uint8_t> bytes, std::string_view name) {
  const std::string label(name);
  if (bytes.empty()) return Error{ErrorCode::kFormat, label + ": empty file, not an image"};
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

Result<Image> read_image(const std::filesystem::path& path) {
  auto bytes = read_file_bytes(path);
  if (!bytes) return bytes.error();
  return decode_image(*bytes, path.string());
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
