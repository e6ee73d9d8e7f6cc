// An engine on a Vulkan device the test creates itself (as an in-vehicle runtime would), with
// queue lock hooks, and inputs in device buffers the caller owns.
#include <gtest/gtest.h>

#include <atomic>
#include <cstring>
#include <mutex>

#include "api_fixtures.hpp"
#include "vkflow/vkflow.h"

namespace vkflow::api_test {
namespace {

// The host application's side: its own instance, device and compute queue.
class OwnDevice {
 public:
  bool create(std::string& why) {
    VkApplicationInfo app{VK_STRUCTURE_TYPE_APPLICATION_INFO};
    app.apiVersion = VK_API_VERSION_1_2;
    VkInstanceCreateInfo ici{VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO};
    ici.pApplicationInfo = &app;
    if (vkCreateInstance(&ici, nullptr, &instance) != VK_SUCCESS)
      return (why = "no instance"), false;
    uint32_t count = 0;
    vkEnumeratePhysicalDevices(instance, &count, nullptr);
    if (count == 0) return (why = "no physical device"), false;
    std::vector<VkPhysicalDevice> devices(count);
    vkEnumeratePhysicalDevices(instance, &count, devices.data());
    physical = devices[0];
    uint32_t families = 0;
    vkGetPhysicalDeviceQueueFamilyProperties(physical, &families, nullptr);
    std::vector<VkQueueFamilyProperties> props(families);
    vkGetPhysicalDeviceQueueFamilyProperties(physical, &families, props.data());
    for (family = 0; family < families; ++family)
      if (props[family].queueFlags & VK_QUEUE_COMPUTE_BIT) break;
    if (family == families) return (why = "no compute queue"), false;
    const float priority = 1.f;
    VkDeviceQueueCreateInfo qci{VK_STRUCTURE_TYPE_DEVICE_QUEUE_CREATE_INFO};
    qci.queueFamilyIndex = family;
    qci.queueCount = 1;
    qci.pQueuePriorities = &priority;
    VkDeviceCreateInfo dci{VK_STRUCTURE_TYPE_DEVICE_CREATE_INFO};
    dci.queueCreateInfoCount = 1;
    dci.pQueueCreateInfos = &qci;
    if (vkCreateDevice(physical, &dci, nullptr, &device) != VK_SUCCESS)
      return (why = "no device"), false;
    vkGetDeviceQueue(device, family, 0, &queue);
    return true;
  }
  // The handles as vkflow takes them (no queue hooks, no 16-bit storage: none is enabled).
  ExternalDevice external() const {
    ExternalDevice e;
    e.instance = instance;
    e.physical_device = physical;
    e.device = device;
    e.queue_family = family;
    e.queue = queue;
    return e;
  }
  ~OwnDevice() {
    for (auto& [buffer, memory] : buffers) {
      vkDestroyBuffer(device, buffer, nullptr);
      vkFreeMemory(device, memory, nullptr);
    }
    if (device) vkDestroyDevice(device, nullptr);
    if (instance) vkDestroyInstance(instance, nullptr);
  }

  // A host-visible transfer source/destination buffer holding `bytes`.
  VkBuffer buffer_with(const std::vector<uint8_t>& bytes) {
    VkBufferCreateInfo bci{VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO};
    bci.size = bytes.size();
    bci.usage = VK_BUFFER_USAGE_TRANSFER_SRC_BIT | VK_BUFFER_USAGE_TRANSFER_DST_BIT;
    VkBuffer buffer = VK_NULL_HANDLE;
    EXPECT_EQ(vkCreateBuffer(device, &bci, nullptr, &buffer), VK_SUCCESS);
    VkMemoryRequirements req;
    vkGetBufferMemoryRequirements(device, buffer, &req);
    VkPhysicalDeviceMemoryProperties mem;
    vkGetPhysicalDeviceMemoryProperties(physical, &mem);
    const VkMemoryPropertyFlags want =
        VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | VK_MEMORY_PROPERTY_HOST_COHERENT_BIT;
    uint32_t type = 0;
    while (type < mem.memoryTypeCount && !((req.memoryTypeBits & (1u << type)) &&
                                           (mem.memoryTypes[type].propertyFlags & want) == want))
      ++type;
    VkMemoryAllocateInfo mai{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO};
    mai.allocationSize = req.size;
    mai.memoryTypeIndex = type;
    VkDeviceMemory memory = VK_NULL_HANDLE;
    EXPECT_EQ(vkAllocateMemory(device, &mai, nullptr, &memory), VK_SUCCESS);
    EXPECT_EQ(vkBindBufferMemory(device, buffer, memory, 0), VK_SUCCESS);
    void* mapped = nullptr;
    EXPECT_EQ(vkMapMemory(device, memory, 0, VK_WHOLE_SIZE, 0, &mapped), VK_SUCCESS);
    std::memcpy(mapped, bytes.data(), bytes.size());
    vkUnmapMemory(device, memory);
    buffers.emplace_back(buffer, memory);
    return buffer;
  }

  // The current contents of a buffer made by buffer_with.
  std::vector<uint8_t> read(VkBuffer buffer, size_t bytes) {
    std::vector<uint8_t> out(bytes);
    for (auto& [b, memory] : buffers) {
      if (b != buffer) continue;
      void* mapped = nullptr;
      EXPECT_EQ(vkMapMemory(device, memory, 0, VK_WHOLE_SIZE, 0, &mapped), VK_SUCCESS);
      std::memcpy(out.data(), mapped, bytes);
      vkUnmapMemory(device, memory);
    }
    return out;
  }

  VkInstance instance = VK_NULL_HANDLE;
  VkPhysicalDevice physical = VK_NULL_HANDLE;
  VkDevice device = VK_NULL_HANDLE;
  uint32_t family = 0;
  VkQueue queue = VK_NULL_HANDLE;
  std::vector<std::pair<VkBuffer, VkDeviceMemory>> buffers;
};

// `lead` bytes of junk, then the image as BGR with rows `stride` apart.
std::vector<uint8_t> bgr_rows(const std::vector<uint8_t>& rgb, int w, int h, size_t stride,
                              size_t lead) {
  std::vector<uint8_t> out(lead + stride * h, 0x5A);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int k = 0; k < 3; ++k)
        out[lead + y * stride + 3 * x + k] = rgb[(size_t(y) * w + x) * 3 + (2 - k)];
  return out;
}

// Both directions from the caller's device buffers (strided BGR at an offset): what the
// host-image call gives, flows and mask, bit for bit.
TEST(ApiExternalDevice, BidirectionalFromDeviceImages) {
  VKFLOW_REQUIRE_GOLDEN();
  const GoldenCase c = load_case("raft_small", 130, 197);
  EstimateOptions options;
  options.iterations = 3;
  const ConsistencyOptions thresholds{0.05f, 2.f};
  OwnDevice host;
  std::string why;
  ASSERT_TRUE(host.create(why)) << why;
  {
    auto engine = Engine::create(weights_path("raft_small"), host.external());
    ASSERT_TRUE(engine.ok()) << engine.error().message;
    auto session = (*engine)->create_session();
    ASSERT_TRUE(session.ok());
    auto want = (*session)->estimate_bidirectional(c.view1(), c.view2(), options, thresholds);
    ASSERT_TRUE(want.ok()) << want.error().message;
    const size_t stride = size_t(c.width) * 3 + 13, lead = 64;
    VkBuffer b1 = host.buffer_with(bgr_rows(c.image1, c.width, c.height, stride, lead));
    VkBuffer b2 = host.buffer_with(bgr_rows(c.image2, c.width, c.height, stride, lead));
    auto got = (*session)->estimate_bidirectional(
        DeviceImage{b1, lead, c.width, c.height, stride, PixelFormat::kBgr8},
        DeviceImage{b2, lead, c.width, c.height, stride, PixelFormat::kBgr8}, options, thresholds);
    ASSERT_TRUE(got.ok()) << got.error().message;
    EXPECT_TRUE(got->forward.uv == want->forward.uv);
    EXPECT_TRUE(got->backward.uv == want->backward.uv);
    EXPECT_EQ(got->consistent, want->consistent);
    auto null_image = (*session)->estimate_bidirectional(
        DeviceImage{VK_NULL_HANDLE, 0, c.width, c.height},
        DeviceImage{b2, lead, c.width, c.height, stride, PixelFormat::kBgr8}, options);
    ASSERT_FALSE(null_image.ok());
    EXPECT_EQ(null_image.error().code, ErrorCode::kInvalidArgument);
  }
}

TEST(ApiExternalDevice, SharesTheCallersDeviceAndBuffers) {
  VKFLOW_REQUIRE_GOLDEN();
  const GoldenCase c = load_case("raft_small", 130, 197);
  EstimateOptions options;
  options.iterations = 3;
  std::vector<float> want;
  {
    auto own = make_engine("raft_small");
    ASSERT_TRUE(own);
    auto s = own->create_session();
    ASSERT_TRUE(s.ok());
    auto r = (*s)->estimate(c.view1(), c.view2(), options);
    ASSERT_TRUE(r.ok()) << r.error().message;
    want = r->uv;
  }

  OwnDevice host;
  std::string why;
  ASSERT_TRUE(host.create(why)) << why;
  std::mutex queue_mutex;
  std::atomic<int> locks{0}, unlocks{0};
  ExternalDevice external = host.external();
  external.lock_queue = [&] {
    queue_mutex.lock();
    ++locks;
  };
  external.unlock_queue = [&] {
    ++unlocks;
    queue_mutex.unlock();
  };
  {
    auto engine = Engine::create(weights_path("raft_small"), external);
    ASSERT_TRUE(engine.ok()) << engine.error().message;
    EXPECT_EQ((*engine)->vulkan_handles().device, host.device);
    auto session = (*engine)->create_session();
    ASSERT_TRUE(session.ok());
    auto r = (*session)->estimate(c.view1(), c.view2(), options);
    ASSERT_TRUE(r.ok()) << r.error().message;
    EXPECT_TRUE(r->uv == want) << "the caller's device gives another result";
    EXPECT_GT(locks.load(), 0);
    EXPECT_EQ(locks.load(), unlocks.load());

    // Device inputs: strided BGR rows at an offset (one copy region per row) ...
    const size_t stride = size_t(c.width) * 3 + 13, lead = 64;
    VkBuffer b1 = host.buffer_with(bgr_rows(c.image1, c.width, c.height, stride, lead));
    VkBuffer b2 = host.buffer_with(bgr_rows(c.image2, c.width, c.height, stride, lead));
    std::vector<float> out(want.size(), -1.f);
    const FlowView view{out.data(), c.width, c.height, 0};
    const DeviceImage d1{b1, lead, c.width, c.height, stride, PixelFormat::kBgr8};
    const DeviceImage d2{b2, lead, c.width, c.height, stride, PixelFormat::kBgr8};
    Status st = (*session)->estimate_into(d1, d2, options, view);
    ASSERT_TRUE(st.ok()) << st.error().message;
    EXPECT_TRUE(out == want) << "strided device images";

    // ... then packed rows in other buffers: same result, and no new recording.
    const uint64_t recordings = (*session)->stats().recordings;
    const size_t packed = size_t(c.width) * 3;
    VkBuffer p1 = host.buffer_with(bgr_rows(c.image1, c.width, c.height, packed, 0));
    VkBuffer p2 = host.buffer_with(bgr_rows(c.image2, c.width, c.height, packed, 0));
    std::fill(out.begin(), out.end(), -1.f);
    st = (*session)->estimate_into(DeviceImage{p1, 0, c.width, c.height, 0, PixelFormat::kBgr8},
                                   DeviceImage{p2, 0, c.width, c.height, 0, PixelFormat::kBgr8},
                                   options, view);
    ASSERT_TRUE(st.ok()) << st.error().message;
    EXPECT_TRUE(out == want) << "packed device images";
    EXPECT_EQ((*session)->stats().recordings, recordings);

    // Fully on the device: device images in, the flow into the caller's buffer (planar).
    const size_t plane = size_t(c.width) * c.height, out_lead = 256;
    const size_t out_bytes = out_lead + 2 * plane * sizeof(float);
    VkBuffer flow_buffer = host.buffer_with(std::vector<uint8_t>(out_bytes, 0));
    st = (*session)->estimate_into(
        d1, d2, options,
        DeviceFlowView{flow_buffer, out_lead, 2 * plane * sizeof(float), c.width, c.height});
    ASSERT_TRUE(st.ok()) << st.error().message;
    const auto bytes = host.read(flow_buffer, out_bytes);
    std::vector<float> planar(2 * plane);
    std::memcpy(planar.data(), bytes.data() + out_lead, planar.size() * sizeof(float));
    bool same = true;
    for (size_t p = 0; p < plane; ++p)
      same = same && planar[p] == want[2 * p] && planar[plane + p] == want[2 * p + 1];
    EXPECT_TRUE(same) << "flow written to a device buffer";
    const Status too_small = (*session)->estimate_into(
        d1, d2, options, DeviceFlowView{flow_buffer, 0, 64, c.width, c.height});
    ASSERT_FALSE(too_small.ok());
    EXPECT_EQ(too_small.error().code, ErrorCode::kInvalidArgument);

    const Status null_buffer = (*session)->estimate_into(
        DeviceImage{VK_NULL_HANDLE, 0, c.width, c.height}, d2, options, view);
    ASSERT_FALSE(null_buffer.ok());
    EXPECT_EQ(null_buffer.error().code, ErrorCode::kInvalidArgument);
  }
  // The engine is gone; the caller's handles are still theirs (destroyed by ~OwnDevice).
  EXPECT_EQ(vkDeviceWaitIdle(host.device), VK_SUCCESS);
}

// The same through the C API: vkflow_external_device_init, options.external_device with lock
// hooks (user_data passed through), and vkflow_session_estimate_device on the caller's buffers.
struct HookCounts {
  std::mutex queue_mutex;
  int locks = 0, unlocks = 0;
};
void lock_hook(void* user) {
  auto* counts = static_cast<HookCounts*>(user);
  counts->queue_mutex.lock();
  ++counts->locks;
}
void unlock_hook(void* user) {
  auto* counts = static_cast<HookCounts*>(user);
  ++counts->unlocks;
  counts->queue_mutex.unlock();
}

TEST(ApiExternalDevice, CApiEstimatesFromTheCallersBuffers) {
  VKFLOW_REQUIRE_GOLDEN();
  const GoldenCase c = load_case("raft_small", 130, 197);
  EstimateOptions cpp_options;
  cpp_options.iterations = 3;
  const std::vector<float> want = own_engine_flow("raft_small", c, cpp_options);
  ASSERT_FALSE(want.empty());

  vkflow_external_device external;
  std::memset(&external, 0x7F, sizeof external);  // init must set every field
  vkflow_external_device_init(&external);
  EXPECT_EQ(external.struct_size, sizeof(vkflow_external_device));
  EXPECT_EQ(external.instance, VK_NULL_HANDLE);
  EXPECT_EQ(external.device, VK_NULL_HANDLE);
  EXPECT_EQ(external.lock_queue, nullptr);
  EXPECT_EQ(external.user_data, nullptr);

  OwnDevice host;
  std::string why;
  ASSERT_TRUE(host.create(why)) << why;
  HookCounts counts;
  external.instance = host.instance;
  external.physical_device = host.physical;
  external.device = host.device;
  external.queue_family = host.family;
  external.queue = host.queue;
  external.lock_queue = lock_hook;
  external.unlock_queue = unlock_hook;
  external.user_data = &counts;
  vkflow_engine_options engine_options;
  vkflow_engine_options_init(&engine_options);
  engine_options.external_device = &external;
  vkflow_engine engine = nullptr;
  ASSERT_EQ(
      vkflow_engine_create_from_file(weights_path("raft_small").c_str(), &engine_options, &engine),
      VKFLOW_OK)
      << vkflow_last_error_message();
  vkflow_session session = nullptr;
  ASSERT_EQ(vkflow_session_create(engine, &session), VKFLOW_OK) << vkflow_last_error_message();

  const size_t stride = size_t(c.width) * 3 + 5, lead = 32;
  VkBuffer b1 = host.buffer_with(bgr_rows(c.image1, c.width, c.height, stride, lead));
  VkBuffer b2 = host.buffer_with(bgr_rows(c.image2, c.width, c.height, stride, lead));
  const vkflow_device_image d1{b1, lead, c.width, c.height, stride, VKFLOW_PIXEL_BGR8};
  const vkflow_device_image d2{b2, lead, c.width, c.height, stride, VKFLOW_PIXEL_BGR8};
  vkflow_estimate_options options;
  vkflow_estimate_options_init(&options);
  options.iterations = 3;
  std::vector<float> out(want.size(), -1.f);
  const vkflow_flow_buffer view{out.data(), c.width, c.height, 0};
  ASSERT_EQ(vkflow_session_estimate_device(session, &d1, &d2, &options, &view), VKFLOW_OK)
      << vkflow_last_error_message();
  EXPECT_TRUE(out == want) << "the C API on the caller's device gives another result";
  EXPECT_GT(counts.locks, 0) << "the lock hook was not called";
  EXPECT_EQ(counts.locks, counts.unlocks);

  const vkflow_device_image null_buffer{VK_NULL_HANDLE, 0, c.width, c.height, 0, VKFLOW_PIXEL_BGR8};
  EXPECT_EQ(vkflow_session_estimate_device(session, &null_buffer, &d2, &options, &view),
            VKFLOW_ERROR_INVALID_ARGUMENT);
  EXPECT_EQ(vkflow_session_estimate_device(session, &d1, nullptr, &options, &view),
            VKFLOW_ERROR_INVALID_ARGUMENT);

  // Both directions from the same buffers: what the host-image call gives.
  std::vector<float> fwd(want.size()), bwd(want.size()), host_fwd(want.size()),
      host_bwd(want.size());
  std::vector<uint8_t> mask(size_t(c.width) * c.height), host_mask(mask.size());
  const vkflow_flow_buffer f{fwd.data(), c.width, c.height, 0}, b{bwd.data(), c.width, c.height, 0};
  const vkflow_flow_buffer hf{host_fwd.data(), c.width, c.height, 0},
      hb{host_bwd.data(), c.width, c.height, 0};
  ASSERT_EQ(vkflow_session_estimate_bidirectional_device(session, &d1, &d2, &options, nullptr, &f,
                                                         &b, mask.data()),
            VKFLOW_OK)
      << vkflow_last_error_message();
  const vkflow_image h1{c.image1.data(), c.width, c.height, 0, VKFLOW_PIXEL_RGB8};
  const vkflow_image h2{c.image2.data(), c.width, c.height, 0, VKFLOW_PIXEL_RGB8};
  ASSERT_EQ(vkflow_session_estimate_bidirectional(session, &h1, &h2, &options, nullptr, &hf, &hb,
                                                  host_mask.data()),
            VKFLOW_OK)
      << vkflow_last_error_message();
  EXPECT_TRUE(fwd == want);
  EXPECT_TRUE(bwd == host_bwd);
  EXPECT_EQ(mask, host_mask);
  EXPECT_EQ(vkflow_session_estimate_bidirectional_device(session, &null_buffer, &d2, &options,
                                                         nullptr, &f, &b, nullptr),
            VKFLOW_ERROR_INVALID_ARGUMENT);
  vkflow_session_destroy(session);
  vkflow_engine_destroy(engine);
  EXPECT_EQ(vkDeviceWaitIdle(host.device), VK_SUCCESS);  // still the caller's
}

// The caller's device was created without 16-bit storage (OwnDevice enables no feature), and
// says so: fp16 is refused at creation, naming what is missing; fp32 works on it.
TEST(ApiExternalDevice, Fp16NeedsTheCallersSixteenBitStorage) {
  VKFLOW_REQUIRE_GOLDEN();
  OwnDevice host;
  std::string why;
  ASSERT_TRUE(host.create(why)) << why;
  ExternalDevice external = host.external();
  EngineOptions options;
  options.precision = Precision::kFp16;
  auto refused = Engine::create(weights_path("raft_small"), external, options);
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.error().code, ErrorCode::kUnsupported);
  EXPECT_NE(refused.error().message.find("16-bit storage"), std::string::npos)
      << refused.error().message;
  options.precision = Precision::kFp32;
  auto engine = Engine::create(weights_path("raft_small"), external, options);
  ASSERT_TRUE(engine.ok()) << engine.error().message;
  EXPECT_EQ((*engine)->precision(), Precision::kFp32);
}

TEST(ApiExternalDevice, RejectsIncompleteHandles) {
  ExternalDevice external;  // all null
  auto engine = Engine::create(weights_path("raft_small"), external);
  ASSERT_FALSE(engine.ok());
  // The weights load first; without fixtures that is the error, otherwise the handles are.
  if (fs::exists(weights_path("raft_small")))
    EXPECT_EQ(engine.error().code, ErrorCode::kInvalidArgument) << engine.error().message;
  else
    EXPECT_EQ(engine.error().code, ErrorCode::kIo) << engine.error().message;
}

}  // namespace
}  // namespace vkflow::api_test
