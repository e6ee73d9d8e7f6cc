// The smallest use of vkflow: optical flow between two images, with nothing but the core
// library (no image library): the images are binary PPM files (P6, 8-bit RGB), which take a
// few lines to read. examples/flow_files reads PNG/JPEG through vkflow's io library instead.
//   flow_pair WEIGHTS IMAGE1.ppm IMAGE2.ppm [ITERATIONS]
#include <vkflow/vkflow.hpp>

#include <cctype>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <optional>
#include <string>
#include <vector>

namespace {

struct RgbImage {
  int width = 0, height = 0;
  std::vector<uint8_t> rgb;  // interleaved RGB, rows packed
};

// The header's next number, skipping whitespace and '#' comments.
std::optional<int> read_header_number(std::istream& in) {
  for (int c = in.peek(); c != EOF; c = in.peek()) {
    if (c == '#') {
      std::string comment;
      std::getline(in, comment);
    } else if (std::isspace(c)) {
      in.get();
    } else {
      break;
    }
  }
  int value = 0;
  if (!(in >> value)) return std::nullopt;
  return value;
}

std::optional<RgbImage> read_ppm(const char* path) {
  std::ifstream in(path, std::ios::binary);
  std::string magic;
  if (!(in >> magic) || magic != "P6") return std::nullopt;
  const auto width = read_header_number(in), height = read_header_number(in);
  const auto max_value = read_header_number(in);
  if (!width || !height || !max_value || *width <= 0 || *height <= 0 || *width > 16384 ||
      *height > 16384 || *max_value != 255)
    return std::nullopt;
  in.get();  // the single whitespace before the pixels
  RgbImage image{*width, *height, std::vector<uint8_t>(size_t(*width) * size_t(*height) * 3)};
  if (!in.read(reinterpret_cast<char*>(image.rgb.data()), std::streamsize(image.rgb.size())))
    return std::nullopt;
  return image;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 4) {
    std::fprintf(stderr, "usage: %s WEIGHTS IMAGE1.ppm IMAGE2.ppm [ITERATIONS]\n", argv[0]);
    return 2;
  }
  const auto image1 = read_ppm(argv[2]);
  const auto image2 = read_ppm(argv[3]);
  if (!image1 || !image2) {
    std::fprintf(stderr, "cannot read the images (binary PPM, P6, 8 bits)\n");
    return 1;
  }
  auto engine = vkflow::Engine::create(std::filesystem::path(argv[1]));
  if (!engine.ok()) {
    std::fprintf(stderr, "vkflow: %s\n", engine.error().message.c_str());
    return 1;
  }
  auto session = (*engine)->create_session();
  if (!session.ok()) {
    std::fprintf(stderr, "vkflow: %s\n", session.error().message.c_str());
    return 1;
  }
  auto view = [](const RgbImage& image) {
    return vkflow::ImageView{image.rgb.data(), image.width, image.height, 0,
                             vkflow::PixelFormat::kRgb8};
  };
  vkflow::EstimateOptions options;
  if (argc > 4) options.iterations = std::atoi(argv[4]);
  auto flow = (*session)->estimate(view(*image1), view(*image2), options);
  if (!flow.ok()) {
    std::fprintf(stderr, "vkflow: %s\n", flow.error().message.c_str());
    return 1;
  }
  double sum_u = 0, sum_v = 0;
  for (size_t i = 0; i < flow->uv.size(); i += 2) {
    sum_u += flow->uv[i];
    sum_v += flow->uv[i + 1];
  }
  const double pixels = double(flow->uv.size() / 2);
  std::printf("vkflow %s on %s: %dx%d, mean flow (%.3f, %.3f) px\n", vkflow::version_string(),
              (*engine)->device().name.c_str(), flow->width, flow->height, sum_u / pixels,
              sum_v / pixels);
  return 0;
}
