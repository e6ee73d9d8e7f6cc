// `vkflow flow` and `vkflow devices`.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <iostream>

#include "cli/cli_args.hpp"
#include "cli/cli_commands.hpp"
#include "cli/cli_common.hpp"
#include "cli/cli_json.hpp"
#include "vkflow/io/flow_viz.hpp"
#include "vkflow/io/metrics.hpp"
#include "vkflow/io/resample.hpp"

namespace vkflow::cli {

namespace fs = std::filesystem;

namespace {

const OptionSpec kFlowOptions[] = {
    {"--output", OptionKind::kValue, "-o"},
    {"--kitti-png", OptionKind::kValue, ""},
    {"--viz", OptionKind::kValue, ""},
    {"--figure", OptionKind::kValue, ""},
    {"--weights", OptionKind::kValue, ""},
    {"--model", OptionKind::kValue, ""},
    {"--iters", OptionKind::kValue, ""},
    {"--corr", OptionKind::kValue, ""},
    {"--precision", OptionKind::kValue, ""},
    {"--kitti", OptionKind::kFlag, ""},
    {"--device", OptionKind::kValue, ""},
    {"--timing", OptionKind::kFlag, ""},
    {"--warmup", OptionKind::kFlag, ""},
    {"--memory-budget", OptionKind::kValue, ""},
    {"--validation", OptionKind::kFlag, ""},
    {"--gt", OptionKind::kValue, ""},
    {"--scale", OptionKind::kValue, ""},
    {"--max-side", OptionKind::kValue, ""},
    {"--backward", OptionKind::kValue, ""},
    {"--consistency", OptionKind::kValue, ""},
    {"--consistency-alpha", OptionKind::kValue, ""},
    {"--consistency-beta", OptionKind::kValue, ""},
};

constexpr std::string_view kPairNames[] = {"IMG1", "IMG2"};

// Per-stage GPU times as a table, then their sum.
void print_timings(const std::vector<StageTime>& timings, double wall_ms) {
  size_t width = 5;
  for (const auto& stage : timings) width = std::max(width, stage.label.size());
  double total = 0;
  std::printf("GPU time per stage (ms):\n");
  for (const auto& stage : timings) {
    std::printf("  %-*s %9.3f\n", static_cast<int>(width), stage.label.c_str(), stage.milliseconds);
    total += stage.milliseconds;
  }
  std::printf("  %-*s %9.3f\n", static_cast<int>(width), "total", total);
  std::printf("wall time of the estimate: %.3f ms\n", wall_ms);
}

// Length scale for the arrows: typical motion (the 90th percentile of |flow|) spans most of
// the grid spacing, so small motion stays visible; never shorter than the true length.
float arrow_scale(const io::FlowField& flow, int spacing) {
  std::vector<float> radii;
  radii.reserve(flow.uv.size() / 2);
  for (size_t i = 0; i + 1 < flow.uv.size(); i += 2)
    radii.push_back(std::hypot(flow.uv[i], flow.uv[i + 1]));
  if (radii.empty()) return 1.f;
  auto rank = radii.begin() + static_cast<std::ptrdiff_t>(radii.size() * 9 / 10);
  std::nth_element(radii.begin(), rank, radii.end());
  const float typical = *rank;
  if (!(typical > 0.f)) return 1.f;
  return std::clamp(0.8f * static_cast<float>(spacing) / typical, 1.f, 10.f);
}

// The colour panel with the wheel as its key, and dark arrows over a blend of frame and colour.
io::Image figure_of(const io::Image& frame1, const io::Image& frame2, const io::FlowField& flow,
                    const io::Image& color) {
  io::Image keyed = color;
  io::draw_color_wheel_legend(keyed, std::max(24, std::min(frame1.width, frame1.height) / 4));
  const int spacing = std::max(8, std::min(frame1.width, frame1.height) / 24);
  const io::Image overlay =
      io::draw_flow_arrows(io::blend_images(frame1, color, 0.5f), flow, spacing,
                           arrow_scale(flow, spacing), io::Rgb{20, 20, 20});
  return io::four_panel_figure(frame1, frame2, keyed, overlay);
}

// The consistency mask as a picture: white = consistent, black = inconsistent; at the input's
// size (nearest neighbour when the flow was computed on a resized pair).
io::Image mask_image(const std::vector<uint8_t>& consistent, int mask_width, int mask_height,
                     int width, int height) {
  io::Image image = io::make_image(width, height);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      const int sx = std::min(mask_width - 1, int(int64_t(x) * mask_width / width));
      const int sy = std::min(mask_height - 1, int(int64_t(y) * mask_height / height));
      const uint8_t v = consistent[size_t(sy) * mask_width + sx] ? 255 : 0;
      std::fill_n(image.rgb.begin() + (ptrdiff_t(y) * width + x) * 3, 3, v);
    }
  return image;
}

}  // namespace

int run_flow(std::span<const std::string> arg_list) {
  const ParsedArgs args = parse_args(arg_list, kFlowOptions);
  expect_positionals(args, kPairNames);
  const auto output = args.value("--output");
  const auto kitti_png = args.value("--kitti-png");
  const auto viz = args.value("--viz");
  const auto figure = args.value("--figure");
  const auto ground_truth_path = args.value("--gt");
  const auto backward_output = args.value("--backward");
  const auto consistency_output = args.value("--consistency");
  if (!output && !kitti_png && !viz && !figure && !ground_truth_path && !backward_output &&
      !consistency_output)
    usage_error(
        "nothing to write: give -o OUT.flo (or --kitti-png, --viz, --figure, --backward, "
        "--consistency; --gt alone scores only)");
  ConsistencyOptions consistency;
  consistency.alpha =
      float(args.real("--consistency-alpha", 0.0, 100.0).value_or(consistency.alpha));
  consistency.beta = float(args.real("--consistency-beta", 0.0, 1e6).value_or(consistency.beta));
  const bool bidirectional = backward_output || consistency_output;
  const auto scale = args.real("--scale", 0.01, 8.0);
  const auto max_side = args.integer("--max-side", kMinImageSide, io::kMaxFlowSide);
  if (scale && max_side) usage_error("give --scale or --max-side, not both");

  EstimateOptions estimate;
  estimate.iterations = args.integer("--iters", 1, 1000).value_or(estimate.iterations);
  if (const auto mode = args.choice("--corr", kCorrelationModes))
    estimate.correlation = *parse_correlation(*mode);
  if (args.has("--kitti")) estimate.padding = PaddingMode::kKittiBottom;

  EngineRequest request;
  if (const auto model = args.choice("--model", kModels))
    request.architecture = parse_architecture(*model);
  request.device = args.value("--device").value_or("");
  if (const auto precision = args.choice("--precision", kPrecisions))
    request.precision = *parse_precision(*precision);
  request.validation = args.has("--validation");
  if (const auto mib = args.integer("--memory-budget", 1, 1 << 20))
    request.memory_budget_bytes = uint64_t(*mib) << 20;

  // Every output is checked before the inputs are read or the device opened,
  // so a bad path fails at once and nothing is written.
  constexpr std::string_view kFlowExtensions[] = {".flo", ".pfm", ".png"};
  constexpr std::string_view kPngExtension[] = {".png"};
  if (output) check_output_file("-o", *output, kFlowExtensions);
  if (kitti_png) check_output_file("--kitti-png", *kitti_png, kPngExtension);
  if (viz) check_output_file("--viz", *viz, kPngExtension);
  if (figure) check_output_file("--figure", *figure, kPngExtension);
  if (backward_output) check_output_file("--backward", *backward_output, kFlowExtensions);
  if (consistency_output) check_output_file("--consistency", *consistency_output, kPngExtension);

  // Inputs first: a bad image should not wait for the device.
  const fs::path path1 = args.positionals[0], path2 = args.positionals[1];
  const io::Image image1 = read_input_image(path1);
  const io::Image image2 = read_input_image(path2);
  check_same_size(image1, path1.string(), image2, path2.string());
  std::optional<io::FlowField> ground_truth;
  if (ground_truth_path) {
    ground_truth = unwrap(io::read_flow(*ground_truth_path));
    if (ground_truth->width != image1.width || ground_truth->height != image1.height)
      fail(ErrorCode::kInvalidArgument,
           "--gt " + *ground_truth_path + " is " + std::to_string(ground_truth->width) + "x" +
               std::to_string(ground_truth->height) + ", the images are " +
               std::to_string(image1.width) + "x" + std::to_string(image1.height));
  }

  // The network sees the pair resized; its flow is brought back to the input's size.
  const io::ScaledSize network = scale ? io::scaled_size(image1.width, image1.height, *scale)
                                 : max_side
                                     ? io::size_within(image1.width, image1.height, *max_side)
                                     : io::ScaledSize{image1.width, image1.height};
  const bool resized = network.width != image1.width || network.height != image1.height;
  if (resized) {
    if (Status size = check_image_size(network.width, network.height); !size.ok())
      fail(size.error().code, "the pair scaled to " + std::to_string(network.width) + "x" +
                                  std::to_string(network.height) + ": " + size.error().message);
  }
  const io::Image input1 =
      resized ? unwrap(io::resize_image(image1, network.width, network.height)) : io::Image{};
  const io::Image input2 =
      resized ? unwrap(io::resize_image(image2, network.width, network.height)) : io::Image{};
  const io::Image& network1 = resized ? input1 : image1;
  const io::Image& network2 = resized ? input2 : image2;

  request.weights = resolve_weights(args.value("--weights"));
  const auto engine = open_engine(request);
  auto session = unwrap_with(engine->create_session(), "cannot create a session");

  // Too large for the device in any mode: the way out is a smaller input.
  const auto check_size = [](const auto& result) {
    if (!result.ok() && result.error().code == ErrorCode::kTooLarge &&
        result.error().hint == ErrorHint::kNone)
      fail(ErrorCode::kTooLarge, "flow estimation failed: " + result.error().message +
                                     "\ntry --max-side N or --scale S (the flow is computed on "
                                     "the resized pair and brought back to the input's size)");
  };
  // Both directions in one call when --backward or --consistency asks for them.
  BidirectionalFlow both;
  const auto run = [&] {
    if (bidirectional) {
      auto result = session->estimate_bidirectional(view_of(network1), view_of(network2), estimate,
                                                    consistency);
      check_size(result);
      both = unwrap_with(std::move(result), "flow estimation failed");
      both.forward.timings = both.timings;
      return both.forward;
    }
    auto flow = session->estimate(view_of(network1), view_of(network2), estimate);
    check_size(flow);
    return unwrap_with(std::move(flow), "flow estimation failed");
  };
  if (args.has("--warmup")) run();
  const auto start = std::chrono::steady_clock::now();
  const Flow flow = run();
  const double wall_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();

  const io::FlowField field =
      resized ? unwrap(io::resize_flow(to_flow_field(flow), image1.width, image1.height))
              : to_flow_field(flow);
  if (output) unwrap(io::write_flow(*output, field));
  if (kitti_png) unwrap(io::write_kitti_png(*kitti_png, field));
  if (viz || figure) {
    const io::Image color = io::flow_to_color(field);
    if (viz) unwrap(io::write_png(*viz, color));
    if (figure) unwrap(io::write_png(*figure, figure_of(image1, image2, field, color)));
  }
  if (backward_output) {
    const io::FlowField backward =
        resized ? unwrap(io::resize_flow(to_flow_field(both.backward), image1.width, image1.height))
                : to_flow_field(both.backward);
    unwrap(io::write_flow(*backward_output, backward));
  }
  size_t consistent_pixels = 0;
  for (const uint8_t c : both.consistent) consistent_pixels += c;
  if (consistency_output)
    unwrap(io::write_png(*consistency_output,
                         mask_image(both.consistent, both.forward.width, both.forward.height,
                                    image1.width, image1.height)));

  std::printf("%dx%d%s, RAFT-%s, %d iterations, %s correlation, on %s; max |flow| %.2f px\n",
              field.width, field.height,
              resized ? (" (computed at " + std::to_string(flow.width) + "x" +
                         std::to_string(flow.height) + ")")
                            .c_str()
                      : "",
              to_string(engine->architecture()), estimate.iterations,
              to_string(flow.correlation_used), engine->device().name.c_str(),
              io::max_flow_radius(field));
  if (bidirectional)
    std::printf(
        "forward-backward consistent: %.2f %% of pixels (alpha %g, beta %g)\n",
        100.0 * double(consistent_pixels) / double(std::max<size_t>(1, both.consistent.size())),
        double(consistency.alpha), double(consistency.beta));
  if (args.has("--timing")) print_timings(flow.timings, wall_ms);
  if (ground_truth) {
    const io::FlowMetrics metrics =
        unwrap_with(io::evaluate_flow(field, *ground_truth),
                    "cannot score the flow against " + *ground_truth_path);
    print_metrics(metrics, size_t(field.width) * size_t(field.height));
  }
  return kExitOk;
}

int run_devices(std::span<const std::string> arg_list) {
  static const OptionSpec kDevicesOptions[] = {{"--json", OptionKind::kFlag, ""}};
  const ParsedArgs args = parse_args(arg_list, kDevicesOptions);
  expect_positionals(args, {});
  const auto devices = unwrap_with(list_devices(), "cannot list Vulkan devices");
  if (args.has("--json")) {
    nlohmann::json listed = nlohmann::json::array();
    for (const auto& device : devices) listed.push_back(device_json(device));
    std::cout << nlohmann::json{{"devices", listed}}.dump(2) << "\n";
    return kExitOk;
  }
  if (devices.empty()) std::printf("no Vulkan devices\n");
  for (const auto& device : devices) {
    std::printf("%u: %s%s\n   uuid %s, storage buffers up to %llu MiB, %llu MiB memory\n",
                device.index, device.name.c_str(), device.is_cpu ? " (CPU)" : "",
                device.uuid.c_str(),
                static_cast<unsigned long long>(device.max_storage_buffer_bytes >> 20),
                static_cast<unsigned long long>(device.device_memory_bytes >> 20));
  }
  return kExitOk;
}

}  // namespace vkflow::cli
