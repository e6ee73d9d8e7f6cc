// Fisheye versions of pinhole pairs with exact flow, and the photometric check of a flow.
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cmath>
#include <string>
#include <system_error>

#include "io/camera_checks.hpp"
#include "vkflow/io/camera.hpp"
#include "vkflow/io/file_bytes.hpp"
#include "vkflow/io/image_io.hpp"

namespace vkflow::io {
namespace {

// Rays closer to the pinhole's image plane than this never reach its image.
constexpr double kMinForwardComponent = 1e-9;

struct Tap {
  size_t index;  // pixel index, row-major
  double weight;
};

// The bilinear neighbours of (x, y) with non-zero weight, in the order (x0, y0), (x0+1, y0),
// (x0, y0+1), (x0+1, y0+1). The caller keeps 0 ≤ x ≤ W−1, 0 ≤ y ≤ H−1; a neighbour past the
// last column or row then always has weight zero and is never touched.
struct BilinearTaps {
  std::array<Tap, 4> taps{};
  int count = 0;

  BilinearTaps(double x, double y, int width) {
    const double x0 = std::floor(x), y0 = std::floor(y);
    const double wx[2] = {1 - (x - x0), x - x0};
    const double wy[2] = {1 - (y - y0), y - y0};
    const size_t base =
        static_cast<size_t>(y0) * static_cast<size_t>(width) + static_cast<size_t>(x0);
    for (int dy = 0; dy < 2; ++dy)
      for (int dx = 0; dx < 2; ++dx) {
        const double weight = wx[dx] * wy[dy];
        if (weight > 0)
          taps[count++] = {base + static_cast<size_t>(dy) * width + static_cast<size_t>(dx),
                           weight};
      }
  }
  const Tap* begin() const { return taps.data(); }
  const Tap* end() const { return taps.data() + count; }
};

bool inside(double x, double y, int width, int height) {
  return x >= 0 && x <= width - 1 && y >= 0 && y <= height - 1;
}

std::array<double, 3> sample_rgb(const Image& image, const BilinearTaps& taps) {
  std::array<double, 3> sum{};
  for (const Tap& tap : taps)
    for (int c = 0; c < 3; ++c) sum[c] += tap.weight * image.rgb[3 * tap.index + c];
  return sum;
}

// The weight-normalised mean over the valid neighbours; none when they carry ≤ half the weight.
std::optional<std::array<double, 2>> sample_flow(const FlowField& flow, const BilinearTaps& taps) {
  double weight = 0, u = 0, v = 0;
  for (const Tap& tap : taps) {
    if (!flow.valid[tap.index]) continue;
    weight += tap.weight;
    u += tap.weight * flow.uv[2 * tap.index];
    v += tap.weight * flow.uv[2 * tap.index + 1];
  }
  if (!(weight > 0.5)) return std::nullopt;
  return std::array<double, 2>{u / weight, v / weight};
}

std::string size_of(int width, int height) {
  return std::to_string(width) + "x" + std::to_string(height);
}

Error invalid(const std::string& problem) {
  return Error{ErrorCode::kInvalidArgument, problem};
}

// Shared input checks of the converter and the warp error.
Status check_pair(const Image& first, const Image& second, const FlowField& flow) {
  if (!is_consistent(first) || !is_consistent(second))
    return invalid("an image's pixel data does not match its size");
  if (!is_consistent(flow)) return invalid("the flow field's data does not match its size");
  if (first.width != second.width || first.height != second.height)
    return invalid("the images differ in size: " + size_of(first.width, first.height) + " and " +
                   size_of(second.width, second.height));
  if (flow.width != first.width || flow.height != first.height)
    return invalid("the flow is " + size_of(flow.width, flow.height) + ", the images " +
                   size_of(first.width, first.height));
  return {};
}

Status write_mask_png(const std::filesystem::path& path, const std::vector<uint8_t>& mask,
                      int width, int height) {
  auto png = capture([&] {
    cv::Mat gray(height, width, CV_8U);
    for (int y = 0; y < height; ++y)
      for (int x = 0; x < width; ++x)
        gray.at<uint8_t>(y, x) = mask[static_cast<size_t>(y) * width + x] ? 255 : 0;
    std::vector<uint8_t> encoded;
    if (!cv::imencode(".png", gray, encoded)) fail(ErrorCode::kInternal, "PNG encoding failed");
    return encoded;
  });
  if (!png) return png.error();
  return write_file_bytes(path, *png);  // atomically replaced, symlinks refused
}

}  // namespace

Result<FisheyeConversion> convert_to_fisheye(const Image& image1, const Image& image2,
                                             const FlowField& flow, const PinholeCamera& pinhole,
                                             const FisheyeCamera& fisheye) {
  if (Status pair = check_pair(image1, image2, flow); !pair.ok()) return pair.error();
  if (pinhole.width != image1.width || pinhole.height != image1.height)
    return invalid("the pinhole camera is " + size_of(pinhole.width, pinhole.height) +
                   ", the images " + size_of(image1.width, image1.height));
  if (!all_finite({pinhole.fx, pinhole.fy, pinhole.cx, pinhole.cy}) ||
      !(pinhole.fx > 0 && pinhole.fy > 0))
    return invalid("the pinhole focal lengths must be positive and its parameters finite");

  const int width = fisheye.width(), height = fisheye.height();
  // Checked before the four full-size buffers are allocated.
  if (width <= 0 || height <= 0 || int64_t{width} * height > kMaxImagePixels)
    return Error{ErrorCode::kTooLarge, "the fisheye size " + size_of(width, height) +
                                           " is outside 1 .. " + std::to_string(kMaxImagePixels) +
                                           " pixels"};
  FisheyeConversion out;
  out.image1 = make_image(width, height);
  out.image2 = make_image(width, height);
  out.flow = make_flow_field(width, height);
  std::fill(out.flow.valid.begin(), out.flow.valid.end(), uint8_t{0});
  out.sees_pinhole.assign(static_cast<size_t>(width) * height, 0);

  const auto pinhole_ray = [&](double x, double y) {
    return Ray{(x - pinhole.cx) / pinhole.fx, (y - pinhole.cy) / pinhole.fy, 1};
  };
  for (int v = 0; v < height; ++v) {
    for (int u = 0; u < width; ++u) {
      const size_t i = static_cast<size_t>(v) * width + u;
      const auto ray = fisheye.unproject({static_cast<double>(u), static_cast<double>(v)});
      if (!ray || !(ray->z > kMinForwardComponent)) continue;
      const double x = pinhole.fx * ray->x / ray->z + pinhole.cx;
      const double y = pinhole.fy * ray->y / ray->z + pinhole.cy;
      if (!inside(x, y, pinhole.width, pinhole.height)) continue;
      out.sees_pinhole[i] = 1;

      const BilinearTaps taps(x, y, pinhole.width);
      for (const auto& [source, target] :
           {std::pair{&image1, &out.image1}, std::pair{&image2, &out.image2}}) {
        const auto rgb = sample_rgb(*source, taps);
        for (int c = 0; c < 3; ++c)
          target->rgb[3 * i + c] = static_cast<uint8_t>(std::clamp(std::lround(rgb[c]), 0L, 255L));
      }

      const auto motion = sample_flow(flow, taps);
      if (!motion) continue;
      const auto start = fisheye.project(pinhole_ray(x, y));
      const auto end = fisheye.project(pinhole_ray(x + (*motion)[0], y + (*motion)[1]));
      if (!start || !end) continue;
      out.flow.uv[2 * i] = static_cast<float>(end->u - start->u);
      out.flow.uv[2 * i + 1] = static_cast<float>(end->v - start->v);
      out.flow.valid[i] = 1;
    }
  }
  return out;
}

Status write_fisheye_conversion(const std::filesystem::path& dir,
                                const FisheyeConversion& conversion) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return Error{ErrorCode::kIo, "cannot create " + dir.string() + ": " + ec.message()};
  const auto& flow = conversion.flow;
  for (const auto& [name, image] :
       {std::pair{"img1.png", &conversion.image1}, std::pair{"img2.png", &conversion.image2}})
    if (Status s = write_png(dir / name, *image); !s.ok()) return s;
  if (Status s = write_flo(dir / "flow.flo", flow); !s.ok()) return s;
  if (Status s = write_mask_png(dir / "valid.png", flow.valid, flow.width, flow.height); !s.ok())
    return s;
  return write_mask_png(dir / "mask.png", conversion.sees_pinhole, flow.width, flow.height);
}

Result<WarpError> photometric_warp_error(const Image& from, const Image& to, const FlowField& flow,
                                         const std::vector<uint8_t>* target_mask) {
  if (Status pair = check_pair(from, to, flow); !pair.ok()) return pair.error();
  if (target_mask && target_mask->size() != flow.valid.size())
    return invalid("the target mask has " + std::to_string(target_mask->size()) + " entries for " +
                   std::to_string(flow.valid.size()) + " pixels");
  double total = 0;
  size_t counted = 0;
  for (int y = 0; y < flow.height; ++y) {
    for (int x = 0; x < flow.width; ++x) {
      const size_t i = static_cast<size_t>(y) * flow.width + x;
      if (!flow.valid[i]) continue;
      const double tx = x + static_cast<double>(flow.uv[2 * i]);
      const double ty = y + static_cast<double>(flow.uv[2 * i + 1]);
      if (!inside(tx, ty, to.width, to.height)) continue;
      const BilinearTaps taps(tx, ty, to.width);
      if (target_mask && std::any_of(taps.begin(), taps.end(),
                                     [&](const Tap& t) { return !(*target_mask)[t.index]; }))
        continue;
      const auto sampled = sample_rgb(to, taps);
      for (int c = 0; c < 3; ++c) total += std::abs(from.rgb[3 * i + c] - sampled[c]);
      ++counted;
    }
  }
  if (counted == 0) return invalid("no pixel with valid flow lands inside the second image");
  return WarpError{total / (3.0 * static_cast<double>(counted)), counted};
}

}  // namespace vkflow::io
