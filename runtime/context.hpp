// The Vulkan instance, the chosen device and its compute queue. Either vkflow creates them,
// or a host application hands in its own (vkflow then never destroys them).
#pragma once

#include <vulkan/vulkan.h>

#include <array>
#include <atomic>
#include <filesystem>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "runtime/error.hpp"
#include "vkflow/device.hpp"

namespace vkflow::rt {

class Allocator;
class PipelineCache;

struct DeviceInfo {
  uint32_t index = 0;
  std::string name;
  std::string uuid;  // VkPhysicalDeviceIDProperties::deviceUUID as 32 hex digits
  uint32_t vendor_id = 0;
  uint32_t device_id = 0;
  // Identifies the driver build whose pipeline cache data this device accepts.
  std::array<uint8_t, VK_UUID_SIZE> pipeline_cache_uuid{};
  VkPhysicalDeviceType type = VK_PHYSICAL_DEVICE_TYPE_OTHER;
  bool is_cpu = false;
  uint32_t api_version = 0;
  uint32_t driver_version = 0;
  uint64_t max_storage_buffer_range = 0;
  uint64_t min_storage_buffer_offset_alignment = 0;
  uint64_t max_texel_buffer_elements = 0;
  uint64_t max_memory_allocation_size = 0;
  uint64_t device_local_heap_bytes = 0;
  uint32_t max_compute_shared_memory = 0;
  uint32_t max_workgroup_invocations = 0;
  std::array<uint32_t, 3> max_workgroup_count{};
  uint32_t max_push_constants_size = 0;
  uint32_t subgroup_size = 0;
  // subgroupShuffle in compute shaders (VK_SUBGROUP_FEATURE_SHUFFLE_BIT).
  bool subgroup_shuffle = false;
  float timestamp_period_ns = 0.f;
  bool timestamps_supported = false;
  // 16-bit floats in storage buffers (storageBuffer16BitAccess): what Precision::kFp16 needs.
  // Supported by the device; for an external device, also enabled by its creator.
  bool storage_16bit = false;
  // VkPhysicalDeviceDriverProperties (empty before Vulkan 1.2): e.g. "llvmpipe", "Mesa 22.3.6".
  std::string driver_name, driver_info;
  struct MemoryHeap {
    uint64_t bytes = 0;
    bool device_local = false;
  };
  std::vector<MemoryHeap> memory_heaps;

  std::string describe() const;  // one line: name, type, key limits
};

// Lists the physical devices the loader reports.
Result<std::vector<DeviceInfo>> enumerate_devices();

struct ContextOptions {
  // "" = automatic (discrete GPU first, then integrated, virtual, CPU); a decimal index; or a
  // UUID (32 hex digits, dashes allowed). The environment variable VKFLOW_DEVICE overrides.
  std::string device;
  // Enable VK_LAYER_KHRONOS_validation, with synchronization validation, and record its
  // messages (the API turns any into ErrorCode::kValidation). VKFLOW_VALIDATION=1 forces it.
  bool validation = false;
  // Refuse device allocations past this many bytes in total (0 = only the device's limit).
  uint64_t device_memory_budget = 0;
  // Always go through staging buffers, even where device memory is host visible (tests the
  // discrete-GPU path on a unified-memory device).
  bool force_staging = false;
  // How long one submission may run before it fails with ErrorCode::kTimeout, in
  // milliseconds (0 = kDefaultFenceTimeoutMs). VKFLOW_FENCE_TIMEOUT_MS overrides.
  uint64_t fence_timeout_ms = 0;
  // Where compiled pipelines persist between processes: one VkPipelineCache file per device
  // and driver build in this folder (created if missing), loaded at creation and written back
  // when the context goes. Empty (or VKFLOW_PIPELINE_CACHE=0) = nothing persists.
  std::filesystem::path pipeline_cache_dir;
  // Tests only: each failure path of the driver, at a chosen point. Counts are 1-based and per
  // context; 0 = never.
  struct FaultInjection {
    // The N-th fence wait reports a timeout without waiting, while the device still runs the
    // work.
    uint64_t time_out_fence_wait = 0;
    // The N-th vkQueueSubmit returns VK_ERROR_DEVICE_LOST as a driver would, without
    // submitting; the context is lost from then on.
    uint64_t lose_device_at_submit = 0;
    // The N-th device memory allocation (vkAllocateMemory) fails with
    // VK_ERROR_OUT_OF_DEVICE_MEMORY.
    uint64_t fail_allocation_at = 0;
    // After the N-th submission, one made-up message goes through the validation layer's
    // callback (validation on only): tests the path from a message to kValidation.
    uint64_t validation_message_after_submit = 0;
  } fault_injection;
};

// Sized for a slow CPU driver under load: a large model at a large size on lavapipe.
inline constexpr uint64_t kDefaultFenceTimeoutMs = 600'000;

class Context {
 public:
  static Result<std::shared_ptr<Context>> create(const ContextOptions& options = {});
  // On a device the caller owns (the public vkflow::ExternalDevice): never destroyed here.
  static Result<std::shared_ptr<Context>> create(const ExternalDevice& external,
                                                 const ContextOptions& options = {});
  ~Context();
  Context(const Context&) = delete;
  Context& operator=(const Context&) = delete;

  VkInstance instance() const { return instance_; }
  VkPhysicalDevice physical_device() const { return physical_device_; }
  VkDevice device() const { return device_; }
  uint32_t queue_family() const { return queue_family_; }
  const DeviceInfo& info() const { return info_; }
  const ContextOptions& options() const { return options_; }
  const VkPhysicalDeviceMemoryProperties& memory_properties() const { return memory_properties_; }

  Allocator& allocator() { return *allocator_; }
  PipelineCache& pipelines() { return *pipelines_; }

  // Submits and waits; serialised with every other submit on this queue. Throws on failure;
  // kTimeout when the fence is not signalled within the timeout. The work may then still be
  // running: the fence is remembered, and settle() must run before anything it uses is freed
  // or re-recorded (CommandBuffer does so; the API's Session and Engine do before their
  // buffers go).
  void submit_and_wait(VkCommandBuffer command_buffer, VkFence fence);
  // The fence timeout in effect (options, environment, default), in milliseconds.
  uint64_t fence_timeout_ms() const { return fence_timeout_ms_; }

  // True once the device reported VK_ERROR_DEVICE_LOST: every later submission fails with
  // kDeviceLost (a new context must be created).
  bool lost() const { return lost_.load(); }
  // Fails with kDeviceLost when lost().
  void require_not_lost() const;

  // After a timeout: true while work that timed out is still running (never blocks).
  bool has_unfinished_work();
  // Waits, without a bound, for every submission that timed out (the driver turns a truly hung
  // device into VK_ERROR_DEVICE_LOST). Cheap when nothing timed out. Never throws.
  void settle() noexcept;
  // settle() for one fence only: before its command buffer is reset or destroyed.
  void settle(VkFence fence) noexcept;

  // Validation layer messages seen so far (debug mode only).
  uint64_t validation_message_count() const { return validation_count_.load(); }
  std::vector<std::string> validation_messages() const;
  void record_validation_message(std::string message);
  // Fails with kValidation, the messages in its text, when the layer reported any message
  // after the first `seen` (a count taken with validation_message_count()).
  void check_validation(uint64_t seen, const std::string& during) const;

 private:
  Context() = default;
  void init_device_objects();
  [[noreturn]] void mark_lost_and_fail(const char* what);

  ContextOptions options_;
  bool owns_handles_ = false;
  VkInstance instance_ = VK_NULL_HANDLE;
  VkDebugUtilsMessengerEXT messenger_ = VK_NULL_HANDLE;
  VkPhysicalDevice physical_device_ = VK_NULL_HANDLE;
  VkDevice device_ = VK_NULL_HANDLE;
  uint32_t queue_family_ = 0;
  VkQueue queue_ = VK_NULL_HANDLE;
  DeviceInfo info_;
  VkPhysicalDeviceMemoryProperties memory_properties_{};
  std::function<void()> lock_queue_, unlock_queue_;
  std::mutex queue_mutex_;
  uint64_t fence_timeout_ms_ = kDefaultFenceTimeoutMs;
  std::atomic<uint64_t> fence_waits_{0};
  std::atomic<uint64_t> submits_{0};
  std::atomic<bool> lost_{false};

  // Fences of submissions that timed out and may still be running.
  std::mutex unfinished_mutex_;
  std::vector<VkFence> unfinished_;
  std::atomic<bool> any_unfinished_{false};

  std::unique_ptr<Allocator> allocator_;
  std::unique_ptr<PipelineCache> pipelines_;

  std::atomic<uint64_t> validation_count_{0};
  mutable std::mutex validation_mutex_;
  std::vector<std::string> validation_messages_;
};

}  // namespace vkflow::rt
