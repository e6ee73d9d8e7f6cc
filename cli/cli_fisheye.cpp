// `vkflow fisheye-convert` and `vkflow flow-direction`.
#include <charconv>
#include <cmath>
#include <cstdio>
#include <sstream>
#include <tuple>

#include "cli/cli_args.hpp"
#include "cli/cli_commands.hpp"
#include "cli/cli_common.hpp"
#include "vkflow/io/camera.hpp"
#include "vkflow/io/datasets.hpp"

namespace vkflow::cli {

namespace fs = std::filesystem;

namespace {

const OptionSpec kConvertOptions[] = {
    {"--camera", OptionKind::kValue, ""},      {"--size", OptionKind::kValue, ""},
    {"--pinhole-fov", OptionKind::kValue, ""}, {"--pinhole", OptionKind::kValue, ""},
    {"--dataset", OptionKind::kList, ""},      {"--limit", OptionKind::kValue, ""},
    {"--output", OptionKind::kValue, "-o"},
};

constexpr std::string_view kTripleNames[] = {"IMG1", "IMG2", "FLOW"};
constexpr double kDefaultPinholeFov = 90;
// How much larger one warping error must be than the other for a verdict.
constexpr double kDirectionMargin = 1.05;

std::string size_text(int width, int height) {
  return std::to_string(width) + "x" + std::to_string(height);
}

// "WxH" within the flow files' and the image readers' limits.
std::pair<int, int> checked_size(const std::string& text) {
  const auto [width, height] = parse_size("--size", text);
  if (width > io::kMaxFlowSide || height > io::kMaxFlowSide)
    usage_error("--size sides must be between 1 and " + std::to_string(io::kMaxFlowSide) +
                ", got " + text);
  // Checked here, before any input is read or buffer allocated.
  if (int64_t{width} * height > io::kMaxImagePixels)
    usage_error("--size " + text + " is " + std::to_string(int64_t{width} * height) +
                " pixels, above the limit of " + std::to_string(io::kMaxImagePixels));
  return {width, height};
}

// "fx,fy,cx,cy".
std::array<double, 4> parse_pinhole(const std::string& text) {
  std::array<double, 4> values{};
  std::stringstream stream(text);
  std::string part;
  size_t count = 0;
  while (std::getline(stream, part, ',')) {
    char* end = nullptr;
    const double value = std::strtod(part.c_str(), &end);
    if (part.empty() || end != part.c_str() + part.size() || !std::isfinite(value) || count == 4)
      usage_error("--pinhole expects four numbers fx,fy,cx,cy, got '" + text + "'");
    values[count++] = value;
  }
  if (count != 4) usage_error("--pinhole expects four numbers fx,fy,cx,cy, got '" + text + "'");
  if (!(values[0] > 0 && values[1] > 0))
    usage_error("--pinhole focal lengths must be positive, got '" + text + "'");
  return values;
}

// How the pinhole camera of each input is made: given intrinsics, or a field of view.
struct PinholeChoice {
  std::optional<std::array<double, 4>> intrinsics;
  double fov_deg = kDefaultPinholeFov;

  io::PinholeCamera for_size(int width, int height) const {
    if (intrinsics) {
      const auto& k = *intrinsics;
      return io::PinholeCamera{k[0], k[1], k[2], k[3], width, height};
    }
    return unwrap(io::PinholeCamera::from_fov(width, height, fov_deg));
  }
};

PinholeChoice parse_pinhole_choice(const ParsedArgs& args) {
  PinholeChoice choice;
  if (args.has("--pinhole") && args.has("--pinhole-fov"))
    usage_error("give either --pinhole or --pinhole-fov, not both");
  if (const auto text = args.value("--pinhole")) choice.intrinsics = parse_pinhole(*text);
  if (const auto fov = args.real("--pinhole-fov", -1e9, 1e9)) {
    if (!(*fov > 0 && *fov < 180))
      usage_error("--pinhole-fov must lie strictly between 0 and 180 degrees, got " +
                  *args.value("--pinhole-fov"));
    choice.fov_deg = *fov;
  }
  return choice;
}

// The calibration at the output size (its own size when --size is absent).
io::FisheyeCamera load_camera(const ParsedArgs& args) {
  const auto path = args.value("--camera");
  if (!path) usage_error("missing --camera CALIB.json (a WoodScape or KITTI-360 MEI calibration)");
  // The requested size is checked before the calibration or any image is read.
  const auto size = args.value("--size");
  int width = 0, height = 0;
  if (size) std::tie(width, height) = checked_size(*size);
  io::FisheyeCamera camera = unwrap_with(io::read_fisheye_calibration(*path), "bad calibration");
  if (size) camera = unwrap_with(camera.resized(width, height), "cannot resize " + *path);
  return camera;
}

struct PinholeInputs {
  io::Image first, second;
  io::FlowField flow;
};

// The two images, then the flow from `read_flow` (a data set's reader applies its masks),
// checked for equal sizes with the files named.
template <class ReadFlow>
PinholeInputs read_inputs(const fs::path& image1, const fs::path& image2, const fs::path& flow_path,
                          ReadFlow read_flow) {
  PinholeInputs in{unwrap(io::read_image(image1)), unwrap(io::read_image(image2)), {}};
  check_same_size(in.first, image1.string(), in.second, image2.string());
  in.flow = read_flow();
  if (in.flow.width != in.first.width || in.flow.height != in.first.height)
    fail(ErrorCode::kInvalidArgument,
         "the flow " + flow_path.string() + " is " + size_text(in.flow.width, in.flow.height) +
             ", the images " + size_text(in.first.width, in.first.height));
  return in;
}

PinholeInputs read_triple(const ParsedArgs& args) {
  const fs::path flow_path = args.positionals[2];
  return read_inputs(args.positionals[0], args.positionals[1], flow_path,
                     [&] { return unwrap(io::read_flow(flow_path)); });
}

io::FisheyeConversion convert_and_write(const PinholeInputs& in, const PinholeChoice& pinhole,
                                        const io::FisheyeCamera& camera, const fs::path& out) {
  auto conversion = unwrap(io::convert_to_fisheye(
      in.first, in.second, in.flow, pinhole.for_size(in.first.width, in.first.height), camera));
  unwrap_with(io::write_fisheye_conversion(out, conversion), "cannot write the outputs");
  return conversion;
}

double percent(const std::vector<uint8_t>& flags) {
  size_t set = 0;
  for (const uint8_t f : flags) set += f ? 1 : 0;
  return flags.empty() ? 0 : 100.0 * static_cast<double>(set) / static_cast<double>(flags.size());
}

std::string coverage(const io::FisheyeConversion& c) {
  char text[96];
  std::snprintf(text, sizeof text, "%.1f %% of pixels see the pinhole image, %.1f %% valid flow",
                percent(c.sees_pinhole), percent(c.flow.valid));
  return text;
}

std::vector<io::FlowSample> dataset_of(const std::string& name, const fs::path& root) {
  if (name == "sintel") {
    std::vector<io::FlowSample> samples;
    for (const char* pass : {"clean", "final"}) {
      auto part = unwrap(io::sintel_samples(root, pass));
      samples.insert(samples.end(), part.begin(), part.end());
    }
    return samples;
  }
  if (name == "kitti") return unwrap(io::kitti15_samples(root));
  return unwrap(io::dataset_samples(name, root));
}

int convert_dataset(const ParsedArgs& args, const io::FisheyeCamera& camera,
                    const PinholeChoice& pinhole, const fs::path& out) {
  const auto& spec = args.list("--dataset");
  if (spec.size() != 2) usage_error("--dataset expects NAME ROOT (sintel|middlebury|chairs|kitti)");
  if (!args.positionals.empty())
    usage_error("unexpected argument '" + args.positionals[0] + "' with --dataset");
  std::vector<io::FlowSample> samples = dataset_of(spec[0], spec[1]);
  std::erase_if(samples, [](const io::FlowSample& s) { return s.flow.empty(); });
  if (const auto limit = args.integer("--limit", 1, 1 << 30))
    if (samples.size() > static_cast<size_t>(*limit)) samples.resize(static_cast<size_t>(*limit));
  if (samples.empty()) fail(ErrorCode::kFormat, spec[1] + ": no sample with ground-truth flow");

  Progress progress(samples.size(), "samples", "samples");
  for (size_t i = 0; i < samples.size(); ++i) {
    const io::FlowSample& sample = samples[i];
    const PinholeInputs in = read_inputs(sample.image1, sample.image2, sample.flow, [&] {
      return unwrap_with(io::read_ground_truth(sample), "sample " + sample.name);
    });
    const auto conversion = convert_and_write(in, pinhole, camera, out / sample.name);
    char line[512];
    std::snprintf(line, sizeof line, "[%zu/%zu] %s: %s", i + 1, samples.size(), sample.name.c_str(),
                  coverage(conversion).c_str());
    progress.update(i + 1, line);
  }
  progress.finish();
  std::printf("converted %zu samples of %s into %s (%s fisheye %s)\n", samples.size(),
              spec[0].c_str(), out.string().c_str(), camera.model_name(),
              size_text(camera.width(), camera.height()).c_str());
  return kExitOk;
}

}  // namespace

int run_fisheye_convert(std::span<const std::string> arg_list) {
  const ParsedArgs args = parse_args(arg_list, kConvertOptions);
  const auto out = args.value("--output");
  if (!out) usage_error("missing -o OUTDIR");
  if (!args.has("--dataset")) expect_positionals(args, kTripleNames);
  if (args.has("--limit") && !args.has("--dataset")) usage_error("--limit goes with --dataset");
  const PinholeChoice pinhole = parse_pinhole_choice(args);
  const io::FisheyeCamera camera = load_camera(args);
  if (args.has("--dataset")) return convert_dataset(args, camera, pinhole, *out);

  const auto conversion = convert_and_write(read_triple(args), pinhole, camera, *out);
  std::printf("wrote %s/{img1.png,img2.png,flow.flo,valid.png,mask.png}: %s fisheye %s; %s\n",
              out->c_str(), camera.model_name(), size_text(camera.width(), camera.height()).c_str(),
              coverage(conversion).c_str());
  return kExitOk;
}

int run_flow_direction(std::span<const std::string> arg_list) {
  const ParsedArgs args = parse_args(arg_list, {});
  expect_positionals(args, kTripleNames);
  const PinholeInputs in = read_triple(args);
  const auto forward =
      unwrap_with(io::photometric_warp_error(in.first, in.second, in.flow), "forward hypothesis");
  const auto backward =
      unwrap_with(io::photometric_warp_error(in.second, in.first, in.flow), "backward hypothesis");
  std::printf("forward  (IMG1(p) ~ IMG2(p + f)): mean error %.3f over %zu px\n", forward.mean,
              forward.pixels);
  std::printf("backward (IMG2(p) ~ IMG1(p + f)): mean error %.3f over %zu px\n", backward.mean,
              backward.pixels);
  const char* verdict = "undecided";
  if (backward.mean > kDirectionMargin * forward.mean) verdict = "forward";
  if (forward.mean > kDirectionMargin * backward.mean) verdict = "backward";
  std::printf("verdict: %s\n", verdict);
  return kExitOk;
}

}  // namespace vkflow::cli
