#include "cli/cli_common.hpp"

#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cstdio>

#include "cli/cli_args.hpp"
#include "cli/cli_checkpoint.hpp"
#include "vkflow/io/file_bytes.hpp"

namespace vkflow::cli {

namespace fs = std::filesystem;

fs::path resolve_weights(const std::optional<std::string>& explicit_path) {
  if (explicit_path) return *explicit_path;
  return unwrap_with(Engine::default_weights_path(), "no --weights given");
}

std::string advice_for(ErrorHint hint) {
  switch (hint) {
    case ErrorHint::kNone:
      return "";
    case ErrorHint::kUseOnTheFlyCorrelation:
      return "\ntry --corr onthefly, which needs far less device memory";
    case ErrorHint::kConvertCheckpoint:
      return "\nconvert it (from the vkflow source tree, with a Python that has PyTorch):\n"
             "  python3 -m weights.convert CHECKPOINT.pth -o W.safetensors";
    case ErrorHint::kPassWeights:
      return "\nconvert an official RAFT checkpoint (from the vkflow source tree, with a Python "
             "that has PyTorch) and pass it with --weights:\n"
             "  python3 -m weights.convert raft-small.pth -o raft-small.safetensors\n"
             "  vkflow flow IMG1 IMG2 -o OUT.flo --weights raft-small.safetensors";
  }
  return "";
}

std::shared_ptr<Engine> open_engine(const EngineRequest& request) {
  EngineOptions options;
  options.device = request.device;
  options.validation = request.validation;
  options.device_memory_budget = request.memory_budget_bytes;
  options.expected_architecture = request.architecture;
  options.precision = request.precision;
  auto engine = Engine::create(request.weights, options);
  if (!engine.ok() && engine.error().hint == ErrorHint::kConvertCheckpoint)
    engine = Engine::create(converted_checkpoint(request.weights), options);
  if (engine.ok()) return std::move(engine).value();
  // Creation fails on the weights or on the device: say which.
  const ErrorCode code = engine.error().code;
  std::string context;
  if (code == ErrorCode::kNoVulkan || code == ErrorCode::kNoDevice ||
      code == ErrorCode::kNoComputeQueue || code == ErrorCode::kDeviceLost) {
    context = "cannot open the Vulkan device";
    if (!request.device.empty()) context += " '" + request.device + "'";
  } else {
    context = "cannot use weights " + request.weights.string();
    if (request.architecture)
      context += std::string(" for --model ") + to_string(*request.architecture);
  }
  fail(code, context + ": " + engine.error().message + advice_for(engine.error().hint),
       engine.error().hint);
}

io::Image read_input_image(const fs::path& path) {
  // The host reader's messages already name the file ("cannot read X: no such file").
  io::Image image = unwrap(io::read_image(path));
  // Checked here too, so a small file is named before the device is opened.
  if (Status size = check_image_size(image.width, image.height); !size.ok())
    fail(size.error().code, path.string() + ": " + size.error().message);
  return image;
}

void check_output_file(std::string_view option, const std::string& path,
                       std::span<const std::string_view> extensions) {
  std::string extension = fs::path(path).extension().string();
  std::transform(extension.begin(), extension.end(), extension.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (Status usable = io::check_output_path(path); !usable.ok())
    fail(usable.error().code, std::string(option) + ": " + usable.error().message);
  if (std::find(extensions.begin(), extensions.end(), extension) == extensions.end()) {
    std::string known;
    for (const auto& candidate : extensions)
      known += (known.empty() ? "" : ", ") + std::string(candidate);
    // The io library encodes pictures as PNG only: say so rather than write PNG bytes
    // under another format's name.
    const bool wants_picture = extensions.size() == 1 && extensions[0] == ".png";
    const bool picture =
        wants_picture && (extension == ".jpg" || extension == ".jpeg" || extension == ".bmp" ||
                          extension == ".tif" || extension == ".tiff" || extension == ".webp");
    usage_error(std::string(option) + " " + path + ": unknown file extension '" + extension +
                "' (want " + known + ")" + (picture ? "; pictures are written as PNG only" : ""));
  }
}

void check_same_size(const io::Image& first, const std::string& first_name, const io::Image& second,
                     const std::string& second_name) {
  if (first.width != second.width || first.height != second.height)
    fail(ErrorCode::kInvalidArgument,
         "the images differ in size: " + first_name + " is " + std::to_string(first.width) + "x" +
             std::to_string(first.height) + ", " + second_name + " is " +
             std::to_string(second.width) + "x" + std::to_string(second.height));
}

ImageView view_of(const io::Image& image) {
  ImageView view;
  view.data = image.rgb.data();
  view.width = image.width;
  view.height = image.height;
  view.format = PixelFormat::kRgb8;
  return view;
}

io::FlowField to_flow_field(const Flow& flow) {
  io::FlowField field = io::make_flow_field(flow.width, flow.height);
  field.uv = flow.uv;
  return field;
}

void print_metrics(const io::FlowMetrics& m, size_t pixels) {
  std::printf(
      "EPE %.4f px, Fl-all %.2f %%, <1px %.2f %%, <3px %.2f %%, <5px %.2f %%, "
      "%zu of %zu pixels valid\n",
      m.epe, 100 * m.fl_all, 100 * m.px1, 100 * m.px3, 100 * m.px5, m.valid_pixels, pixels);
}

std::string rate_text(double per_second) {
  // A CPU driver does 0.05 pairs/s, a GPU hundreds: the same two decimals fit neither.
  const int decimals = per_second >= 100 ? 0 : per_second >= 10 ? 1 : per_second >= 1 ? 2 : 3;
  char text[32];
  std::snprintf(text, sizeof text, "%.*f", decimals, per_second);
  return text;
}

Progress::Progress(size_t total, std::string items, std::string rate_unit)
    : total_(total),
      items_(std::move(items)),
      rate_unit_(std::move(rate_unit)),
      terminal_(isatty(fileno(stderr)) != 0),
      start_(std::chrono::steady_clock::now()) {}

void Progress::update(size_t done, const std::string& log_line) {
  if (!terminal_) {
    std::fprintf(stderr, "%s\n", log_line.c_str());
    return;
  }
  const double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  const double rate = elapsed > 0 ? static_cast<double>(done) / elapsed : 0;
  const double eta = rate > 0 && total_ > done ? static_cast<double>(total_ - done) / rate : 0;
  constexpr size_t kWidth = 30;
  const size_t filled = total_ ? std::min(kWidth, done * kWidth / total_) : kWidth;
  std::fprintf(stderr, "\r[%s%s] %zu/%zu %s  %s %s/s  ETA %.0f s ",
               std::string(filled, '#').c_str(), std::string(kWidth - filled, '.').c_str(), done,
               total_, items_.c_str(), rate_text(rate).c_str(), rate_unit_.c_str(), eta);
  std::fflush(stderr);
}

void Progress::finish() const {
  if (terminal_) std::fputc('\n', stderr);
}

}  // namespace vkflow::cli
