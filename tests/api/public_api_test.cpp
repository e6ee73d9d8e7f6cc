// Public functions no other test reaches: Engine::weights_metadata, KITTI padding through the
// public API (against a padding done by hand), list_devices and device selection,
// Session::last_timings, and in the C API the warm-start reset and every estimate option.
#include <gtest/gtest.h>

#include <algorithm>
#include <cctype>
#include <fstream>
#include <iterator>
#include <map>
#include <string>
#include <vector>

#include "api_fixtures.hpp"
#include "vkflow/vkflow.h"

namespace vkflow::api_test {
namespace {

// The metadata the test itself writes into a copy of the golden weights comes back verbatim;
// keys the file does not have give "".
TEST(ApiPublic, WeightsMetadataReturnsTheFilesEntries) {
  VKFLOW_REQUIRE_GOLDEN();
  auto file = st::read_safetensors(weights_path("raft_small"));
  ASSERT_TRUE(file.ok()) << file.error().message;
  std::map<std::string, std::string> metadata = file->metadata;
  metadata["note"] = "written by public_api_test, 42";
  metadata["empty"] = "";
  const std::vector<uint8_t> bytes = st::serialize_safetensors(file->tensors, metadata);
  auto engine = Engine::create(std::span<const uint8_t>(bytes));
  ASSERT_TRUE(engine.ok()) << engine.error().message;
  EXPECT_EQ((*engine)->weights_metadata("note"), "written by public_api_test, 42");
  EXPECT_EQ((*engine)->weights_metadata("empty"), "");
  EXPECT_EQ((*engine)->weights_metadata("no such key"), "");
  ASSERT_FALSE(file->metadata.empty()) << "the golden weights carry metadata";
  for (const auto& [key, value] : file->metadata)
    EXPECT_EQ((*engine)->weights_metadata(key), value) << key;
}

// Edge replication to a multiple of 8: `left` columns on the left, the rest on the right, and
// `top` rows on top, the rest at the bottom.
std::vector<uint8_t> pad_by_hand(const std::vector<uint8_t>& rgb, int w, int h, int left, int top,
                                 int padded_w, int padded_h) {
  std::vector<uint8_t> out(size_t(padded_w) * padded_h * 3);
  for (int y = 0; y < padded_h; ++y)
    for (int x = 0; x < padded_w; ++x) {
      const int sy = std::clamp(y - top, 0, h - 1), sx = std::clamp(x - left, 0, w - 1);
      for (int k = 0; k < 3; ++k)
        out[(size_t(y) * padded_w + x) * 3 + k] = rgb[(size_t(sy) * w + sx) * 3 + k];
    }
  return out;
}

// The flow of the padded pair, cropped back to w x h.
std::vector<float> crop(const std::vector<float>& uv, int padded_w, int w, int h, int left,
                        int top) {
  std::vector<float> out(size_t(2) * w * h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int k = 0; k < 2; ++k)
        out[(size_t(y) * w + x) * 2 + k] = uv[((size_t(y) + top) * padded_w + x + left) * 2 + k];
  return out;
}

// 130x197 needs 6 rows and 3 columns. KITTI padding puts every row at the bottom (columns as
// centred: 1 left, 2 right); the network then sees exactly the hand-padded images, which need
// no padding, so the cropped flow must be equal to float rounding (measured: identical).
TEST(ApiPublic, KittiPaddingEqualsPaddingByHand) {
  VKFLOW_REQUIRE_GOLDEN();
  const GoldenCase c = load_case("raft_small", 130, 197);
  auto engine = make_engine("raft_small");
  ASSERT_TRUE(engine);
  auto session = engine->create_session();
  ASSERT_TRUE(session.ok());
  EstimateOptions options;
  options.iterations = 3;
  options.padding = PaddingMode::kKittiBottom;
  auto kitti = (*session)->estimate(c.view1(), c.view2(), options);
  ASSERT_TRUE(kitti.ok()) << kitti.error().message;
  ASSERT_EQ(kitti->width, c.width);
  ASSERT_EQ(kitti->height, c.height);

  const int pw = 200, ph = 136;
  const auto a = pad_by_hand(c.image1, c.width, c.height, 1, 0, pw, ph);
  const auto b = pad_by_hand(c.image2, c.width, c.height, 1, 0, pw, ph);
  options.padding = PaddingMode::kCentered;  // nothing to pad: the mode must not matter
  auto padded = (*session)->estimate(ImageView{a.data(), pw, ph, 0, PixelFormat::kRgb8},
                                     ImageView{b.data(), pw, ph, 0, PixelFormat::kRgb8}, options);
  ASSERT_TRUE(padded.ok()) << padded.error().message;
  const auto want = crop(padded->uv, pw, c.width, c.height, 1, 0);
  EXPECT_LE(max_abs_diff(kitti->uv, want, "kitti vs padded by hand"), 1e-5);

  // Centred padding (3 rows on top) gives another flow: the comparison above can fail.
  auto centred = (*session)->estimate(c.view1(), c.view2(), options);
  ASSERT_TRUE(centred.ok()) << centred.error().message;
  EXPECT_GT(max_abs_diff(centred->uv, want, "centred vs kitti padded by hand"), 1e-3);
}

// Through the C API: warm start changes the second frame; after the reset the next frame is
// the cold one again, bit for bit.
TEST(ApiPublic, CApiResetWarmStartMakesTheNextFrameCold) {
  VKFLOW_REQUIRE_GOLDEN();
  const GoldenCase c = load_case("raft_small", 128, 160);
  vkflow_engine engine = nullptr;
  ASSERT_EQ(vkflow_engine_create_from_file(weights_path("raft_small").c_str(), nullptr, &engine),
            VKFLOW_OK)
      << vkflow_last_error_message();
  vkflow_session session = nullptr;
  ASSERT_EQ(vkflow_session_create(engine, &session), VKFLOW_OK) << vkflow_last_error_message();
  vkflow_engine_destroy(engine);

  vkflow_estimate_options options;
  vkflow_estimate_options_init(&options);
  options.iterations = 3;
  options.warm_start = 1;
  const vkflow_image a{c.image1.data(), c.width, c.height, 0, VKFLOW_PIXEL_RGB8};
  const vkflow_image b{c.image2.data(), c.width, c.height, 0, VKFLOW_PIXEL_RGB8};
  std::vector<std::vector<float>> flows(4, std::vector<float>(size_t(2) * c.width * c.height));
  const auto frame = [&](int i) {
    const vkflow_flow_buffer out{flows[i].data(), c.width, c.height, 0};
    return vkflow_session_estimate(session, &a, &b, &options, &out);
  };
  ASSERT_EQ(frame(0), VKFLOW_OK) << vkflow_last_error_message();  // cold: nothing before
  ASSERT_EQ(frame(1), VKFLOW_OK) << vkflow_last_error_message();  // warm
  vkflow_session_reset_warm_start(session);
  ASSERT_EQ(frame(2), VKFLOW_OK) << vkflow_last_error_message();  // cold again
  ASSERT_EQ(frame(3), VKFLOW_OK) << vkflow_last_error_message();  // warm again
  EXPECT_FALSE(flows[1] == flows[0]) << "warm start had no effect";
  EXPECT_TRUE(flows[2] == flows[0]) << "the reset did not make the next frame cold";
  EXPECT_TRUE(flows[3] == flows[1]);
  vkflow_session_destroy(session);
}

// Every device listed once, in index order, with a 32-digit UUID; an engine asked for a
// device by UUID or by index runs on that one, and an unknown one is kNoDevice.
TEST(ApiPublic, ListedDevicesCanBeChosenByUuidAndIndex) {
  VKFLOW_REQUIRE_GOLDEN();
  auto devices = list_devices();
  ASSERT_TRUE(devices.ok()) << devices.error().message;
  ASSERT_FALSE(devices->empty());
  for (size_t i = 0; i < devices->size(); ++i) {
    const DeviceDescription& d = (*devices)[i];
    EXPECT_EQ(d.index, i);
    EXPECT_FALSE(d.name.empty());
    EXPECT_EQ(d.uuid.size(), 32u) << d.uuid;
    EXPECT_TRUE(std::all_of(d.uuid.begin(), d.uuid.end(), [](char ch) {
      return std::isxdigit(static_cast<unsigned char>(ch)) != 0;
    })) << d.uuid;
    EXPECT_GT(d.max_storage_buffer_bytes, 0u);
    EXPECT_NE(d.summary.find(d.name), std::string::npos) << d.summary;
  }
  const DeviceDescription& last = devices->back();
  for (const std::string& choice : {last.uuid, std::to_string(last.index)}) {
    EngineOptions options;
    options.device = choice;
    auto engine = Engine::create(weights_path("raft_small"), options);
    ASSERT_TRUE(engine.ok()) << choice << ": " << engine.error().message;
    EXPECT_EQ((*engine)->device().uuid, last.uuid) << choice;
    EXPECT_EQ((*engine)->device().name, last.name) << choice;
  }
  EngineOptions unknown;
  unknown.device = std::to_string(devices->size());  // one past the last index
  auto engine = Engine::create(weights_path("raft_small"), unknown);
  ASSERT_FALSE(engine.ok());
  EXPECT_EQ(engine.error().code, ErrorCode::kNoDevice) << engine.error().message;
}

// last_timings is the timing list of the latest call: the one the Flow carried, one entry per
// iteration, none before the first call.
TEST(ApiPublic, LastTimingsAreThoseOfTheLatestCall) {
  VKFLOW_REQUIRE_GOLDEN();
  const GoldenCase c = load_case("raft_small", 128, 160);
  auto engine = make_engine("raft_small");
  ASSERT_TRUE(engine);
  auto session = engine->create_session();
  ASSERT_TRUE(session.ok());
  EXPECT_TRUE((*session)->last_timings().empty());
  for (const int iterations : {2, 4}) {
    EstimateOptions options;
    options.iterations = iterations;
    auto r = (*session)->estimate(c.view1(), c.view2(), options);
    ASSERT_TRUE(r.ok()) << r.error().message;
    const auto timings = (*session)->last_timings();
    ASSERT_EQ(timings.size(), r->timings.size());
    int iteration_entries = 0;
    for (size_t i = 0; i < timings.size(); ++i) {
      EXPECT_EQ(timings[i].label, r->timings[i].label);
      EXPECT_EQ(timings[i].milliseconds, r->timings[i].milliseconds);
      EXPECT_GE(timings[i].milliseconds, 0.0) << timings[i].label;
      iteration_entries += timings[i].label.rfind("iteration", 0) == 0;
    }
    EXPECT_EQ(iteration_entries, iterations);
  }
}

// The C API's estimate options and output stride map onto the C++ API's (itself checked
// against torchvision and against padding by hand): each option gives the C++ result exactly.
TEST(ApiPublic, CApiEstimateOptionsMapOntoTheCppOptions) {
  VKFLOW_REQUIRE_GOLDEN();
  const GoldenCase c = load_case("raft_small", 130, 197);
  auto engine = make_engine("raft_small");
  ASSERT_TRUE(engine);
  auto cpp_session = engine->create_session();
  ASSERT_TRUE(cpp_session.ok());
  vkflow_engine c_engine = nullptr;
  ASSERT_EQ(vkflow_engine_create_from_file(weights_path("raft_small").c_str(), nullptr, &c_engine),
            VKFLOW_OK)
      << vkflow_last_error_message();
  vkflow_session session = nullptr;
  ASSERT_EQ(vkflow_session_create(c_engine, &session), VKFLOW_OK);
  vkflow_engine_destroy(c_engine);
  const vkflow_image a{c.image1.data(), c.width, c.height, 0, VKFLOW_PIXEL_RGB8};
  const vkflow_image b{c.image2.data(), c.width, c.height, 0, VKFLOW_PIXEL_RGB8};

  struct Case {
    const char* what;
    int32_t correlation, padding, resolution;
    EstimateOptions cpp;
  };
  std::vector<Case> cases(3);
  cases[0] = {"on the fly",
              VKFLOW_CORRELATION_ON_THE_FLY,
              VKFLOW_PADDING_CENTERED,
              VKFLOW_RESOLUTION_FULL,
              {}};
  cases[0].cpp.correlation = CorrelationMode::kOnTheFly;
  cases[1] = {"kitti padding",
              VKFLOW_CORRELATION_VOLUME,
              VKFLOW_PADDING_KITTI_BOTTOM,
              VKFLOW_RESOLUTION_FULL,
              {}};
  cases[1].cpp.correlation = CorrelationMode::kVolume;
  cases[1].cpp.padding = PaddingMode::kKittiBottom;
  cases[2] = {"low resolution",
              VKFLOW_CORRELATION_AUTO,
              VKFLOW_PADDING_CENTERED,
              VKFLOW_RESOLUTION_LOW,
              {}};
  cases[2].cpp.resolution = OutputResolution::kLow;
  std::vector<float> previous;
  for (Case& k : cases) {
    k.cpp.iterations = 2;
    auto want = (*cpp_session)->estimate(c.view1(), c.view2(), k.cpp);
    ASSERT_TRUE(want.ok()) << k.what << ": " << want.error().message;
    vkflow_estimate_options options;
    vkflow_estimate_options_init(&options);
    options.iterations = 2;
    options.correlation = k.correlation;
    options.padding = k.padding;
    options.resolution = k.resolution;
    // Rows 3 floats wider than the flow: the gaps must stay as they were.
    const size_t stride = size_t(2) * want->width + 3;
    std::vector<float> out(stride * want->height, 7.f);
    const vkflow_flow_buffer view{out.data(), want->width, want->height, stride};
    ASSERT_EQ(vkflow_session_estimate(session, &a, &b, &options, &view), VKFLOW_OK)
        << k.what << ": " << vkflow_last_error_message();
    std::vector<float> packed;
    bool gaps_kept = true;
    for (int y = 0; y < want->height; ++y) {
      packed.insert(packed.end(), out.begin() + y * stride,
                    out.begin() + y * stride + 2 * want->width);
      for (size_t x = 2 * size_t(want->width); x < stride; ++x)
        gaps_kept = gaps_kept && out[y * stride + x] == 7.f;
    }
    EXPECT_TRUE(gaps_kept) << k.what;
    EXPECT_TRUE(packed == want->uv) << k.what;
    EXPECT_FALSE(packed == previous) << k.what << " gave the previous case's flow";
    previous = packed;
  }
  // The low-resolution grid of a 130x197 input: 136x200 / 8.
  vkflow_estimate_options low;
  vkflow_estimate_options_init(&low);
  low.resolution = VKFLOW_RESOLUTION_LOW;
  std::vector<float> small(size_t(2) * 25 * 17);
  const vkflow_flow_buffer small_view{small.data(), 25, 17, 0};
  EXPECT_EQ(vkflow_session_estimate(session, &a, &b, &low, &small_view), VKFLOW_OK)
      << vkflow_last_error_message();
  vkflow_session_destroy(session);
}

// The C API's engine options reach the engine: weights from memory, the device by index (an
// unknown one is VKFLOW_ERROR_NO_DEVICE), and the memory budget (a budget below the weights'
// size fails naming it). And a volume over the device's binding limit carries the hint.
TEST(ApiPublic, CApiEngineOptionsReachTheEngine) {
  VKFLOW_REQUIRE_GOLDEN();
  std::ifstream in(weights_path("raft_small"), std::ios::binary);
  const std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(in)),
                                   std::istreambuf_iterator<char>());
  ASSERT_FALSE(bytes.empty());
  auto devices = list_devices();
  ASSERT_TRUE(devices.ok() && !devices->empty());

  vkflow_engine_options options;
  vkflow_engine_options_init(&options);
  const std::string last_index = std::to_string(devices->back().index);
  options.device = last_index.c_str();
  vkflow_engine engine = nullptr;
  ASSERT_EQ(vkflow_engine_create_from_memory(bytes.data(), bytes.size(), &options, &engine),
            VKFLOW_OK)
      << vkflow_last_error_message();
  EXPECT_EQ(vkflow_engine_architecture(engine), VKFLOW_ARCHITECTURE_SMALL);
  EXPECT_EQ(std::string(vkflow_engine_device_name(engine)), devices->back().name);

  // 2048x2048 -> a 256x256 grid: a 16 GiB level-0 volume of 2^32 values, past every device's
  // storage binding and texel buffer limit: refused before anything is allocated.
  {
    vkflow_session session = nullptr;
    ASSERT_EQ(vkflow_session_create(engine, &session), VKFLOW_OK);
    const std::vector<uint8_t> big(size_t(2048) * 2048 * 3, 100);
    const vkflow_image image{big.data(), 2048, 2048, 0, VKFLOW_PIXEL_RGB8};
    std::vector<float> flow(size_t(2) * 2048 * 2048);
    const vkflow_flow_buffer out{flow.data(), 2048, 2048, 0};
    vkflow_estimate_options volume;
    vkflow_estimate_options_init(&volume);
    volume.correlation = VKFLOW_CORRELATION_VOLUME;
    EXPECT_EQ(vkflow_session_estimate(session, &image, &image, &volume, &out),
              VKFLOW_ERROR_TOO_LARGE);
    EXPECT_EQ(vkflow_last_error_hint(), VKFLOW_HINT_USE_ON_THE_FLY_CORRELATION)
        << vkflow_last_error_message();
    vkflow_session_destroy(session);
  }
  vkflow_engine_destroy(engine);

  const std::string past_the_last = std::to_string(devices->size());
  options.device = past_the_last.c_str();
  engine = nullptr;
  EXPECT_EQ(vkflow_engine_create_from_memory(bytes.data(), bytes.size(), &options, &engine),
            VKFLOW_ERROR_NO_DEVICE);
  EXPECT_EQ(engine, nullptr);

  // The RAFT-small weights alone are ~4 MiB of floats: a 1 MiB budget cannot hold them.
  options.device = nullptr;
  options.device_memory_budget = 1 << 20;
  vkflow_status status =
      vkflow_engine_create_from_memory(bytes.data(), bytes.size(), &options, &engine);
  if (status == VKFLOW_OK) {  // the budget may bite at the first frame instead
    vkflow_session session = nullptr;
    status = vkflow_session_create(engine, &session);
    if (status == VKFLOW_OK) {
      const GoldenCase c = load_case("raft_small", 128, 160);
      const vkflow_image a{c.image1.data(), c.width, c.height, 0, VKFLOW_PIXEL_RGB8};
      std::vector<float> flow(size_t(2) * c.width * c.height);
      const vkflow_flow_buffer out{flow.data(), c.width, c.height, 0};
      status = vkflow_session_estimate(session, &a, &a, nullptr, &out);
      vkflow_session_destroy(session);
    }
    vkflow_engine_destroy(engine);
  }
  EXPECT_EQ(status, VKFLOW_ERROR_OUT_OF_DEVICE_MEMORY) << vkflow_last_error_message();
  EXPECT_NE(std::string(vkflow_last_error_message()).find("budget"), std::string::npos)
      << vkflow_last_error_message();

  // A 1 ms fence timeout: a CPU device (lavapipe, as in CI) takes hundreds of ms per frame, so
  // the frame must time out; a fast GPU might not, so only CPU devices check it (a device
  // property, read before the run).
  if (devices->front().is_cpu) {
    options.device_memory_budget = 0;
    options.device = "0";
    options.fence_timeout_ms = 1;
    engine = nullptr;
    ASSERT_EQ(vkflow_engine_create_from_memory(bytes.data(), bytes.size(), &options, &engine),
              VKFLOW_OK)
        << vkflow_last_error_message();
    vkflow_session session = nullptr;
    ASSERT_EQ(vkflow_session_create(engine, &session), VKFLOW_OK);
    const GoldenCase c = load_case("raft_small", 128, 160);
    const vkflow_image a{c.image1.data(), c.width, c.height, 0, VKFLOW_PIXEL_RGB8};
    std::vector<float> flow(size_t(2) * c.width * c.height);
    const vkflow_flow_buffer out{flow.data(), c.width, c.height, 0};
    EXPECT_EQ(vkflow_session_estimate(session, &a, &a, nullptr, &out), VKFLOW_ERROR_TIMEOUT)
        << vkflow_last_error_message();
    vkflow_session_destroy(session);
    vkflow_engine_destroy(engine);
  }
}

}  // namespace
}  // namespace vkflow::api_test
