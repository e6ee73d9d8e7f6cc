// vkflow's C++ API: dense optical flow (RAFT) on any Vulkan device.
//
// An Engine holds one model's weights on one device and is shared by any number of Sessions,
// one per camera stream. A Session owns its buffers and warm-start state; after the first frame
// of a given size it allocates nothing. Sessions of one engine may run on different threads at
// the same time; one session is used by one thread at a time (a call that overlaps another on
// the same session fails with ErrorCode::kBusy and changes nothing).
//
// Lifetimes: a session holds shared ownership of the engine's model and device, so it keeps
// working after its Engine is destroyed; the device goes when the last of them goes.
//
// Errors: every function returns a Result / Status carrying an ErrorCode, a message and an
// ErrorHint (the remedy, if one applies). No exception leaves the library and nothing in it
// aborts or exits.
#pragma once

#include <vulkan/vulkan.h>

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "vkflow/device.hpp"
#include "vkflow/error.hpp"
#include "vkflow/types.hpp"

namespace vkflow {

// The library's semantic version (one place: the top-level CMakeLists.txt).
struct Version {
  int major, minor, patch;
};
Version version();
// "MAJOR.MINOR.PATCH", static storage.
const char* version_string();

struct DeviceDescription {
  uint32_t index = 0;
  std::string name;
  std::string uuid;  // 32 hex digits
  bool is_cpu = false;
  uint64_t max_storage_buffer_bytes = 0;
  uint64_t device_memory_bytes = 0;  // the largest device-local memory heap
  std::string summary;               // one line for logs
  // What an integrator porting to a board asks about first (vkflow devices --json).
  VkPhysicalDeviceType type = VK_PHYSICAL_DEVICE_TYPE_OTHER;
  uint32_t api_version = 0;     // VK_MAKE_API_VERSION-encoded
  uint32_t driver_version = 0;  // vendor-encoded (lavapipe reports 1)
  // As vkflow uses it: the device's limit, or less under VKFLOW_MAX_TEXEL_ELEMENTS.
  uint64_t max_texel_buffer_elements = 0;
  uint64_t max_memory_allocation_bytes = 0;
  uint32_t max_compute_shared_memory_bytes = 0;
  uint32_t subgroup_size = 0;
  bool timestamps_supported = false;     // per-stage timings need them
  bool storage_16bit = false;            // 16-bit storage: what Precision::kFp16 needs
  std::string driver_name, driver_info;  // e.g. "llvmpipe", "Mesa 22.3.6" (Vulkan 1.2 devices)
  struct MemoryHeap {
    uint64_t bytes = 0;
    bool device_local = false;
  };
  std::vector<MemoryHeap> memory_heaps;  // every heap the device reports, in its order
};

// "discrete-gpu", "integrated-gpu", "virtual-gpu", "cpu" or "other".
inline const char* device_type_name(VkPhysicalDeviceType type) {
  switch (type) {
    case VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU:
      return "discrete-gpu";
    case VK_PHYSICAL_DEVICE_TYPE_INTEGRATED_GPU:
      return "integrated-gpu";
    case VK_PHYSICAL_DEVICE_TYPE_VIRTUAL_GPU:
      return "virtual-gpu";
    case VK_PHYSICAL_DEVICE_TYPE_CPU:
      return "cpu";
    default:
      return "other";
  }
}

// Lists the Vulkan devices the loader reports.
Result<std::vector<DeviceDescription>> list_devices();

struct EngineOptions {
  // "" = automatic (discrete GPU first); a device index; or a UUID. VKFLOW_DEVICE overrides.
  std::string device;
  // Enable VK_LAYER_KHRONOS_validation (also VKFLOW_VALIDATION=1).
  bool validation = false;
  // Refuse device allocations past this many bytes (0 = no limit beyond the device's).
  uint64_t device_memory_budget = 0;
  // Fail unless the weights are of this architecture.
  std::optional<Architecture> expected_architecture;
  // How values are kept on the device between kernels (types.hpp). kFp16 fails at creation on
  // a device without 16-bit storage.
  Precision precision = Precision::kFp32;
  // How long one submission may run, in milliseconds, before the call fails with
  // ErrorCode::kTimeout (0 = 600 s, sized for a slow CPU driver). VKFLOW_FENCE_TIMEOUT_MS
  // overrides. After a timeout the device may still be running that work: nothing it uses is
  // freed until it ends (destroying the session or engine waits for it), and calls on the
  // engine's sessions fail with kTimeout until it has ended.
  uint64_t fence_timeout_ms = 0;
  // Where compiled pipelines persist between processes (the driver's VkPipelineCache data,
  // one file per device and driver build): "" = $VKFLOW_PIPELINE_CACHE_DIR, else
  // $XDG_CACHE_HOME/vkflow, else ~/.cache/vkflow. VKFLOW_PIPELINE_CACHE=0 or
  // persist_pipelines = false keeps nothing. Drivers that compile at creation (NVIDIA, AMD)
  // then skip compiling in later processes; lavapipe compiles at the first dispatch and keeps
  // little here (Mesa's own shader cache, MESA_SHADER_CACHE_DIR, is what it reuses).
  std::filesystem::path pipeline_cache_dir;
  bool persist_pipelines = true;
  // For testing an application's error handling: make the driver fail at a chosen point, as
  // a real one would. Counts are 1-based, per engine; 0 = never.
  struct FaultInjection {
    uint64_t time_out_fence_wait = 0;    // the N-th fence wait times out (kTimeout)
    uint64_t lose_device_at_submit = 0;  // the N-th submission loses the device (kDeviceLost)
    uint64_t fail_allocation_at = 0;     // the N-th device allocation fails (kOutOfDeviceMemory)
    // With validation on: after the N-th submission one made-up message reaches the layer's
    // callback, and the call fails with kValidation and its text.
    uint64_t validation_message_after_submit = 0;
    // Copy through staging buffers even where device memory is host visible, as on a discrete
    // GPU: engine creation then submits (the weights' upload), so its faults can be tested.
    bool force_staging = false;
  } fault_injection;
};

// An image in host memory, in any PixelFormat (types.hpp): 8-bit RGB/BGR/gray, 16-bit RGB/gray
// or NV12, converted on the device.
struct ImageView {
  const uint8_t* data = nullptr;
  int width = 0, height = 0;
  size_t row_stride = 0;  // bytes between rows; 0 = row_bytes(format, width)
  PixelFormat format = PixelFormat::kRgb8;
};

// An image (any PixelFormat) already on the engine's device, in a caller-owned buffer
// with VK_BUFFER_USAGE_TRANSFER_SRC_BIT (copied on the device, never through the host).
struct DeviceImage {
  VkBuffer buffer = VK_NULL_HANDLE;
  VkDeviceSize offset = 0;
  int width = 0, height = 0;
  size_t row_stride = 0;
  PixelFormat format = PixelFormat::kRgb8;
};

enum class OutputResolution { kFull, kLow };

struct EstimateOptions {
  int iterations = 12;
  CorrelationMode correlation = CorrelationMode::kAuto;
  PaddingMode padding = PaddingMode::kCentered;
  OutputResolution resolution = OutputResolution::kFull;
  // Initialise from the previous frame's low-resolution flow, forward-splatted (RAFT's video
  // warm start). The first frame of a session, or one after reset_warm_start(), starts cold.
  bool warm_start = false;
  // Every flow is checked on the device for NaN and infinite values: by default a call whose
  // flow has any fails with ErrorCode::kNonFinite; set this to get the flow anyway, with the
  // count in Flow::non_finite (or Session::last_non_finite() after an _into call).
  bool allow_non_finite = false;
};

struct StageTime {
  std::string label;
  double milliseconds;
};

// Interleaved (u, v) per pixel, u to the right, v down, from image 1 to image 2.
struct Flow {
  int width = 0, height = 0;
  std::vector<float> uv;
  CorrelationMode correlation_used = CorrelationMode::kVolume;
  std::vector<StageTime> timings;  // GPU timestamps per stage of this call
  uint64_t non_finite = 0;         // NaN and infinite values (EstimateOptions::allow_non_finite)
};

// The thresholds of the forward-backward check (Session::estimate_bidirectional): a pixel p is
// consistent when |f + b∘f|² < alpha (|f|² + |b∘f|²) + beta, f the forward flow at p and b∘f
// the backward flow sampled bilinearly at p + f(p) (the usual values, Sundaram et al. 2010).
// These flag wrong flow as well as occlusions; alpha 0.5, beta 4 make the mask an occlusion
// mask (calibrated on generated scenes, README "Forward-backward consistency").
struct ConsistencyOptions {
  float alpha = 0.01f;
  float beta = 0.5f;  // pixels²
};

// Both directions of one pair and where they agree.
struct BidirectionalFlow {
  Flow forward;   // image 1 to image 2
  Flow backward;  // image 2 to image 1
  // Full resolution only (empty at OutputResolution::kLow): width × height bytes, row-major,
  // 1 = consistent, 0 = inconsistent (occluded, or a wrong match) or p + f(p) outside the image
  // (no backward flow to compare with: counted as inconsistent).
  std::vector<uint8_t> consistent;
  std::vector<StageTime> timings;  // GPU timestamps per stage, both directions
};

// Caller-owned memory for a result: width * height * 2 floats, rows `row_stride_floats` apart
// (0 = width * 2).
struct FlowView {
  float* data = nullptr;
  int width = 0, height = 0;
  size_t row_stride_floats = 0;
};

// A caller-owned buffer on the engine's device (VK_BUFFER_USAGE_TRANSFER_DST_BIT) for a result
// that stays on the device: planar float32, the u plane then the v plane, width × height each
// (the input size at full resolution, the padded size / 8 at low resolution), from `offset`.
// `size` is the bytes available from offset; the call fails if the flow does not fit.
struct DeviceFlowView {
  VkBuffer buffer = VK_NULL_HANDLE;
  VkDeviceSize offset = 0, size = 0;
  int width = 0, height = 0;
};

// The Vulkan objects an engine runs on (its own or the caller's), e.g. to create the buffers of
// DeviceImage inputs on the right device. vkflow owns them unless they came from ExternalDevice.
struct VulkanHandles {
  VkInstance instance = VK_NULL_HANDLE;
  VkPhysicalDevice physical_device = VK_NULL_HANDLE;
  VkDevice device = VK_NULL_HANDLE;
  uint32_t queue_family = 0;
};

struct SessionStats {
  uint64_t frames = 0;
  uint64_t device_allocations = 0;  // vkAllocateMemory calls made for this session
  uint64_t buffers_created = 0;
  uint64_t recordings = 0;  // command sequences recorded
};

// An engine's device memory as vkflow's allocator holds it, for the model and every session
// together: the blocks it reserved from the driver (vkAllocateMemory, staging memory included)
// and the bytes of them that live buffers use. Blocks are kept until the engine and all its
// sessions are gone (freed buffers are reused, so steady-state frames allocate nothing), so
// reserved_bytes never shrinks: it is also the peak reserved.
struct DeviceMemoryStats {
  uint64_t reserved_bytes = 0;   // memory blocks allocated from the device
  uint64_t live_bytes = 0;       // used by buffers that exist now
  uint64_t peak_live_bytes = 0;  // the most live_bytes has been
  uint64_t allocations = 0;      // vkAllocateMemory calls so far
};

class Session;

// What Engine::warmup did.
struct WarmupReport {
  double milliseconds = 0;                    // wall time of the warm-up frames, compiling included
  uint64_t pipelines = 0;                     // compute pipelines the engine holds afterwards
  std::filesystem::path pipeline_cache_file;  // "" when nothing persists
  uint64_t pipeline_cache_bytes = 0;          // written now (0: unchanged, or nothing persists)
};

class Engine {
 public:
  // The default model's file: $VKFLOW_WEIGHTS if set (which must then be a file), else the
  // copy installed with the library, else the one in vkflow's source tree. Fails with
  // ErrorHint::kPassWeights, naming every place it looked, when there is none.
  static Result<std::filesystem::path> default_weights_path();

  // The default model (see default_weights_path) on a device vkflow picks.
  static Result<std::shared_ptr<Engine>> create(const EngineOptions& options = {});
  // Weights: a vkflow safetensors file (weights/convert.py writes them) or its bytes.
  static Result<std::shared_ptr<Engine>> create(const std::filesystem::path& weights,
                                                const EngineOptions& options = {});
  static Result<std::shared_ptr<Engine>> create(std::span<const uint8_t> weights,
                                                const EngineOptions& options = {});
  static Result<std::shared_ptr<Engine>> create(const std::filesystem::path& weights,
                                                const ExternalDevice& device,
                                                const EngineOptions& options = {});
  static Result<std::shared_ptr<Engine>> create(std::span<const uint8_t> weights,
                                                const ExternalDevice& device,
                                                const EngineOptions& options = {});
  // Sessions keep what they need alive: an engine may be destroyed before its sessions, which
  // keep working. Waits for work that timed out before freeing anything.
  ~Engine();

  // The architecture of the loaded weights.
  Architecture architecture() const;
  // EngineOptions::precision.
  Precision precision() const;
  // The device the engine runs on.
  const DeviceDescription& device() const;
  // Its Vulkan handles.
  VulkanHandles vulkan_handles() const;
  // Metadata of the weights file (e.g. "source").
  std::string weights_metadata(const std::string& key) const;
  // Which correlation mode kAuto picks for this input size on this device.
  CorrelationMode resolve_correlation(int width, int height) const;
  // Validation-layer messages seen so far (debug mode).
  uint64_t validation_message_count() const;
  // Device memory reserved and in use now, and the peak in use, over the model and every
  // session of this engine (a figure to size a device's budget with; bench prints it).
  DeviceMemoryStats memory_stats() const;

  // A new stream: its own device buffers (made at its first frame) and warm-start state.
  Result<std::unique_ptr<Session>> create_session();
  // Runs a throw-away frame of this size with these options, so that every pipeline such a frame
  // uses is created and compiled, then writes the pipeline cache file. Drivers that compile at
  // creation keep the result for later processes; on lavapipe, which compiles at the first
  // dispatch, it spares this process's first real frame (and fills Mesa's shader cache for the
  // next).
  Result<WarmupReport> warmup(int width, int height, const EstimateOptions& options = {});

  struct Impl;

 private:
  explicit Engine(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
  friend class Session;
};

class Session {
 public:
  // Waits for work of this session that timed out before freeing its buffers.
  ~Session();
  // Estimates the flow from image1 to image2 (same size, each side >= kMinImageSide) into a new
  // Flow: the input size, or the padded size / 8 for OutputResolution::kLow. Allocates it.
  Result<Flow> estimate(const ImageView& image1, const ImageView& image2,
                        const EstimateOptions& options = {});
  // Writes into caller memory (no allocation in steady state); `out` must be the input size
  // (full resolution) or the padded size / 8 (low resolution).
  Status estimate_into(const ImageView& image1, const ImageView& image2,
                       const EstimateOptions& options, const FlowView& out);
  // Images already on the device; the result into caller memory. The buffers must be on this
  // engine's device (see Engine::vulkan_handles) and hold offset + (height - 1) * row_stride +
  // width * 3 bytes; they may change from call to call without re-recording.
  Status estimate_into(const DeviceImage& image1, const DeviceImage& image2,
                       const EstimateOptions& options, const FlowView& out);
  // The result copied into a device buffer (no transfer through the host): from host images,
  // or, for a fully on-device path, from device images.
  Status estimate_into(const ImageView& image1, const ImageView& image2,
                       const EstimateOptions& options, const DeviceFlowView& out);
  Status estimate_into(const DeviceImage& image1, const DeviceImage& image2,
                       const EstimateOptions& options, const DeviceFlowView& out);
  // Forward and backward flow of one pair in one submission, and their consistency mask. The
  // feature encoder runs once per image; the backward pass runs the context encoder on image 2
  // and its own correlation of (image 2, image 1) features, so from a cold start `backward` is
  // bitwise what estimate(image2, image1, options) gives. With options.warm_start, each
  // direction starts from its own previous flow: the forward one from the session's last frame
  // (as estimate does), the backward one from the last frame's backward flow, carried to this
  // frame at constant velocity, if that frame was bidirectional too (else it starts cold).
  Result<BidirectionalFlow> estimate_bidirectional(const ImageView& image1, const ImageView& image2,
                                                   const EstimateOptions& options = {},
                                                   const ConsistencyOptions& consistency = {});
  // The same from images already on the device (as estimate_into's DeviceImage form).
  Result<BidirectionalFlow> estimate_bidirectional(const DeviceImage& image1,
                                                   const DeviceImage& image2,
                                                   const EstimateOptions& options = {},
                                                   const ConsistencyOptions& consistency = {});
  // Forgets the previous frame (the next warm-started call starts cold).
  void reset_warm_start();
  // NaN and infinite values in the most recent call's flow (both directions for a
  // bidirectional call); non-zero only with EstimateOptions::allow_non_finite.
  uint64_t last_non_finite() const;
  // GPU timings per stage of the most recent call.
  std::vector<StageTime> last_timings() const;
  // Frames, allocations and recordings so far (the steady-state check).
  SessionStats stats() const;

  struct Impl;

 private:
  friend class Engine;
  explicit Session(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace vkflow
