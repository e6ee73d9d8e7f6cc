// `vkflow video`: flow for every consecutive pair of a video, an image folder or a glob.
#include <glob.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "cli/cli_args.hpp"
#include "cli/cli_commands.hpp"
#include "cli/cli_common.hpp"
#include "vkflow/io/file_bytes.hpp"
#include "vkflow/io/flow_viz.hpp"

namespace vkflow::cli {

namespace fs = std::filesystem;

namespace {

const OptionSpec kVideoOptions[] = {
    {"--output", OptionKind::kValue, "-o"},  {"--step", OptionKind::kValue, ""},
    {"--flo", OptionKind::kFlag, ""},        {"--png", OptionKind::kFlag, ""},
    {"--mp4", OptionKind::kValue, ""},       {"--warm-start", OptionKind::kFlag, ""},
    {"--iters", OptionKind::kValue, ""},     {"--weights", OptionKind::kValue, ""},
    {"--max-flow", OptionKind::kValue, ""},  {"--corr", OptionKind::kValue, ""},
    {"--device", OptionKind::kValue, ""},    {"--validation", OptionKind::kFlag, ""},
    {"--precision", OptionKind::kValue, ""}, {"--fps", OptionKind::kValue, ""},
    {"--codec", OptionKind::kValue, ""},
};

// Frames per second of the --mp4 figure video when neither --fps nor the input says.
constexpr double kDefaultFps = 10.0;

// A FourCC: four printable characters (mp4v, avc1, MJPG, ...).
int parse_fourcc(const std::string& text) {
  if (text.size() != 4 ||
      !std::all_of(text.begin(), text.end(), [](char c) { return c > ' ' && c < 0x7f; }))
    usage_error("--codec expects a four-character code such as mp4v or MJPG, got '" + text + "'");
  return cv::VideoWriter::fourcc(text[0], text[1], text[2], text[3]);
}

constexpr std::string_view kInputName[] = {"INPUT"};

bool is_image_name(const fs::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  for (const char* known : {".png", ".jpg", ".jpeg", ".ppm", ".pgm", ".bmp", ".tif", ".tiff"})
    if (ext == known) return true;
  return false;
}

// Frames one at a time, from a video file or a sorted list of image files.
class FrameSource {
 public:
  explicit FrameSource(const std::string& input) {
    std::error_code ec;
    if (fs::is_directory(input, ec)) {
      for (const auto& entry : fs::directory_iterator(input, ec))
        if (entry.is_regular_file() && is_image_name(entry.path())) files_.push_back(entry.path());
      if (files_.empty()) fail(ErrorCode::kIo, "no image files in folder " + input);
    } else if (input.find_first_of("*?[") != std::string::npos) {
      glob_t matches{};
      if (glob(input.c_str(), 0, nullptr, &matches) == 0)
        for (size_t i = 0; i < matches.gl_pathc; ++i) files_.emplace_back(matches.gl_pathv[i]);
      globfree(&matches);
      if (files_.empty()) fail(ErrorCode::kIo, "no files match " + input);
    } else if (fs::is_regular_file(input, ec)) {
      if (!video_.open(input) || !video_.isOpened())
        fail(ErrorCode::kFormat, "cannot open " + input + " as a video");
      total_ = static_cast<int>(video_.get(cv::CAP_PROP_FRAME_COUNT));
      return;
    } else {
      fail(ErrorCode::kIo, "no such file, folder or glob match: " + input);
    }
    std::sort(files_.begin(), files_.end());
    total_ = static_cast<int>(files_.size());
  }

  // Frames in the input (a video's count is the container's estimate; 0 if unknown).
  int total() const { return total_; }
  // A video's frame rate as its container states it; 0 for images or when unknown.
  double fps() const {
    if (!files_.empty() || !video_.isOpened()) return 0;
    const double fps = video_.get(cv::CAP_PROP_FPS);
    return std::isfinite(fps) && fps > 0 ? fps : 0;
  }

  // Image files carry names worth keeping in the outputs, unless two share a stem (a glob over
  // several folders); a video's frames only have numbers.
  bool has_file_names() const {
    std::vector<std::string> stems;
    for (const auto& file : files_) stems.push_back(file.stem().string());
    std::sort(stems.begin(), stems.end());
    return !stems.empty() && std::adjacent_find(stems.begin(), stems.end()) == stems.end();
  }

  // The next frame as RGB, or nullopt at the end; `name` describes it for logs.
  // `stem` is the file name without its extension, or the frame number for a video.
  std::optional<io::Image> next(std::string& name, std::string& stem) {
    const int index = position_++;
    if (!files_.empty()) {
      if (index >= static_cast<int>(files_.size())) return std::nullopt;
      name = files_[index].filename().string();
      stem = files_[index].stem().string();
      return read_input_image(files_[index]);
    }
    cv::Mat bgr;
    if (!video_.read(bgr) || bgr.empty()) return std::nullopt;
    name = "frame " + std::to_string(index);
    stem = std::to_string(index);
    if (bgr.type() != CV_8UC3) fail(ErrorCode::kUnsupported, "video frames must be 8-bit colour");
    io::Image image = io::make_image(bgr.cols, bgr.rows);
    cv::Mat rgb(bgr.rows, bgr.cols, CV_8UC3, image.rgb.data());
    cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
    return image;
  }

  // Skips `count` frames (for --step); false at the end.
  bool skip(int count) {
    std::string ignored;
    for (int i = 0; i < count; ++i) {
      if (!files_.empty()) {
        if (position_ >= static_cast<int>(files_.size())) return false;
        ++position_;
      } else if (!video_.grab()) {
        return false;
      } else {
        ++position_;
      }
    }
    return true;
  }

 private:
  std::vector<fs::path> files_;
  cv::VideoCapture video_;
  int total_ = 0;
  int position_ = 0;
};

// The figure of `vkflow flow --figure`: colour with legend, dark arrows on a frame/colour blend.
io::Image video_figure(const io::Image& frame1, const io::Image& frame2, const io::FlowField& flow,
                       const io::Image& color, float radius) {
  io::Image keyed = color;
  io::draw_color_wheel_legend(keyed, std::max(24, std::min(frame1.width, frame1.height) / 4));
  const int spacing = std::max(8, std::min(frame1.width, frame1.height) / 24);
  // One arrow scale for the whole video (from the fixed colour radius): the colour radius
  // spans most of the grid spacing, never shorter than the true length.
  const float scale = std::clamp(0.8f * static_cast<float>(spacing) / radius, 1.f, 10.f);
  const io::Image overlay = io::draw_flow_arrows(io::blend_images(frame1, color, 0.5f), flow,
                                                 spacing, scale, io::Rgb{20, 20, 20});
  return io::four_panel_figure(frame1, frame2, keyed, overlay);
}

std::string numbered(const char* prefix, int index, const char* extension) {
  char name[64];
  std::snprintf(name, sizeof name, "%s%06d%s", prefix, index, extension);
  return name;
}

// The output of one pair: flow_<first frame's stem> for image files (so frame_0016.png gives
// flow_frame_0016.flo), flow_<pair number, 6 digits> for a video.
std::string output_name(bool named_frames, const std::string& first_stem, int pair,
                        const char* extension) {
  if (named_frames) return "flow_" + first_stem + extension;
  return numbered("flow_", pair, extension);
}

}  // namespace

int run_video(std::span<const std::string> arg_list) {
  const ParsedArgs args = parse_args(arg_list, kVideoOptions);
  expect_positionals(args, kInputName);
  const auto output = args.value("--output");
  if (!output) usage_error("give the output folder with -o DIR");
  const int step = args.integer("--step", 1, 100000).value_or(1);
  const auto mp4 = args.value("--mp4");
  // Without a format, .flo files: the flow itself is the point of the command.
  const bool write_flo = args.has("--flo") || (!args.has("--png") && !mp4);
  const bool write_png = args.has("--png");
  const auto fixed_radius = args.real("--max-flow", 1e-3, 1e6);
  const auto fps_option = args.real("--fps", 0.01, 1000);
  const int fourcc = parse_fourcc(args.value("--codec").value_or("mp4v"));
  if ((fps_option || args.has("--codec")) && !mp4) usage_error("--fps and --codec need --mp4");

  EstimateOptions estimate;
  estimate.iterations = args.integer("--iters", 1, 1000).value_or(estimate.iterations);
  estimate.warm_start = args.has("--warm-start");
  if (const auto mode = args.choice("--corr", kCorrelationModes))
    estimate.correlation = *parse_correlation(*mode);

  FrameSource source(args.positionals[0]);
  std::error_code ec;
  fs::create_directories(*output, ec);
  if (ec) fail(ErrorCode::kIo, "cannot create " + *output + ": " + ec.message());
  // The outputs are checked before any frame is read or computed (the video may lie in the
  // folder just made).
  if (Status usable = io::check_output_path(fs::path(*output) / "flow.flo"); !usable.ok())
    fail(usable.error().code, "-o: " + usable.error().message);
  constexpr std::string_view kMp4Extension[] = {".mp4"};
  if (mp4) check_output_file("--mp4", *mp4, kMp4Extension);

  // One figure per pair: the input's own rate, thinned by --step, keeps real time.
  const double fps = fps_option         ? *fps_option
                     : source.fps() > 0 ? source.fps() / step
                                        : kDefaultFps;

  std::string name1, stem1;
  auto first = source.next(name1, stem1);
  if (!first) fail(ErrorCode::kFormat, "no frames in " + args.positionals[0]);
  io::Image previous = std::move(*first);

  EngineRequest request;
  request.weights = resolve_weights(args.value("--weights"));
  request.device = args.value("--device").value_or("");
  if (const auto precision = args.choice("--precision", kPrecisions))
    request.precision = *parse_precision(*precision);
  request.validation = args.has("--validation");
  const auto engine = open_engine(request);
  auto session = unwrap_with(engine->create_session(), "cannot create a session");

  const int total_pairs = source.total() > 1 ? (source.total() - 1) / step : 0;
  Progress progress(size_t(total_pairs), "pairs", "pairs");
  // One result buffer for the whole run: estimate_into writes into it without allocating.
  io::FlowField field = io::make_flow_field(previous.width, previous.height);
  FlowView out{field.uv.data(), field.width, field.height, 0};
  std::optional<float> radius;
  if (fixed_radius) radius = static_cast<float>(*fixed_radius);
  cv::VideoWriter writer;
  SessionStats after_first{};
  int pairs = 0;
  const bool named = source.has_file_names();
  const auto start = std::chrono::steady_clock::now();

  for (;;) {
    if (step > 1 && !source.skip(step - 1)) break;
    std::string name2, stem2;
    auto next = source.next(name2, stem2);
    if (!next) break;
    check_same_size(previous, name1, *next, name2);
    const auto pair_start = std::chrono::steady_clock::now();
    unwrap_with(session->estimate_into(view_of(previous), view_of(*next), estimate, out),
                "flow estimation failed on " + name1 + " -> " + name2);
    const double pair_seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - pair_start).count();
    if (pairs == 0) after_first = session->stats();

    // Without --max-flow, the first pair's radius stays for the whole video (no flicker).
    if (!radius) radius = std::max(1.f, io::max_flow_radius(field));
    if (write_flo) {
      const fs::path path = fs::path(*output) / output_name(named, stem1, pairs, ".flo");
      unwrap_with(io::write_flo(path, field), "cannot write " + path.string());
    }
    if (write_png || mp4) {
      const io::Image color = io::flow_to_color(field, radius);
      if (write_png) {
        const fs::path path = fs::path(*output) / output_name(named, stem1, pairs, ".png");
        unwrap_with(io::write_png(path, color), "cannot write " + path.string());
      }
      if (mp4) {
        const io::Image figure = video_figure(previous, *next, field, color, *radius);
        if (!writer.isOpened() &&
            !writer.open(*mp4, fourcc, fps, cv::Size(figure.width, figure.height)))
          fail(ErrorCode::kIo, "cannot open " + *mp4 + " for writing a video with codec " +
                                   args.value("--codec").value_or("mp4v") +
                                   " (this OpenCV may lack it; mp4v always works)");
        cv::Mat rgb(figure.height, figure.width, CV_8UC3, const_cast<uint8_t*>(figure.rgb.data()));
        cv::Mat bgr;
        cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
        writer.write(bgr);
      }
    }
    ++pairs;
    char line[256];
    std::snprintf(line, sizeof line, "pair %d/%d %s -> %s: %.2f s, max |flow| %.2f px", pairs,
                  total_pairs, name1.c_str(), name2.c_str(), pair_seconds,
                  io::max_flow_radius(field));
    progress.update(size_t(pairs), line);
    previous = std::move(*next);
    name1 = name2;
    stem1 = stem2;
  }
  progress.finish();
  if (pairs == 0) fail(ErrorCode::kFormat, "fewer than two frames in " + args.positionals[0]);
  if (writer.isOpened()) {
    writer.release();
    // OpenCV falls back to another codec, without an error, when the container cannot hold
    // the one asked for: say which one the file has.
    const int written = static_cast<int>(cv::VideoCapture(*mp4).get(cv::CAP_PROP_FOURCC));
    if (written != fourcc) {
      std::string tag(4, ' ');
      for (int i = 0; i < 4; ++i) tag[size_t(i)] = static_cast<char>((written >> (8 * i)) & 0xff);
      std::fprintf(stderr,
                   "vkflow video: %s was written with codec %s, not %s (not available "
                   "for MP4 in this OpenCV)\n",
                   mp4->c_str(), tag.c_str(), args.value("--codec").value_or("mp4v").c_str());
    }
  }

  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const SessionStats stats = session->stats();
  std::printf("%d pairs, %dx%d, RAFT-%s, %d iterations%s, %s pairs/s\n", pairs, field.width,
              field.height, to_string(engine->architecture()), estimate.iterations,
              estimate.warm_start ? ", warm start" : "", rate_text(pairs / seconds).c_str());
  // The steady-state check: everything is allocated during the first pair.
  std::printf(
      "device allocations %llu, buffers %llu; after the first pair: %llu allocations, "
      "%llu new buffers\n",
      static_cast<unsigned long long>(stats.device_allocations),
      static_cast<unsigned long long>(stats.buffers_created),
      static_cast<unsigned long long>(stats.device_allocations - after_first.device_allocations),
      static_cast<unsigned long long>(stats.buffers_created - after_first.buffers_created));
  return kExitOk;
}

}  // namespace vkflow::cli
