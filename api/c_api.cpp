// The C API (include/vkflow/vkflow.h) over the C++ API: handles name C++ objects in a
// registry, errors become status codes plus a thread-local message.
#include "vkflow/vkflow.h"

#include <algorithm>
#include <cstring>
#include <memory>
#include <mutex>
#include <string>
#include <unordered_map>
#include <vector>

#include "vkflow/vkflow.hpp"

namespace {

// Handles. A C caller can pass a destroyed handle, or anything at all; dereferencing it would
// be a use-after-free. So a handle is not a pointer to the object but a number the registry
// hands out once and never again (the generation: a 64-bit count, so a stale handle never
// names a newer object), tagged with a magic per kind, so an engine passed as a session, or a
// stray value, is recognised. A lookup shares ownership for the length of the call, so a
// destroy on another thread during a call frees the object only when the call ends.
//
// This registry is the library's one piece of process-wide mutable state, and it lives in the
// C API only: C has no ownership to check a handle with, and the C++ API needs none of it.
template <class Object>
class HandleRegistry {
 public:
  explicit HandleRegistry(uint64_t magic) : magic_(magic) {}

  uint64_t add(std::shared_ptr<Object> object) {
    std::lock_guard lock(mutex_);
    const uint64_t handle = ((++generation_) << kTagBits) | magic_;
    live_.emplace(handle, std::move(object));
    return handle;
  }
  std::shared_ptr<Object> find(uint64_t handle) const {
    if ((handle & kTagMask) != magic_) return nullptr;
    std::lock_guard lock(mutex_);
    auto it = live_.find(handle);
    return it == live_.end() ? nullptr : it->second;
  }
  // The object, for its last owner to drop outside the lock (its destructor may wait).
  std::shared_ptr<Object> remove(uint64_t handle) {
    if ((handle & kTagMask) != magic_) return nullptr;
    std::lock_guard lock(mutex_);
    auto it = live_.find(handle);
    if (it == live_.end()) return nullptr;
    std::shared_ptr<Object> object = std::move(it->second);
    live_.erase(it);
    return object;
  }

 private:
  static constexpr int kTagBits = 12;
  static constexpr uint64_t kTagMask = (uint64_t{1} << kTagBits) - 1;
  const uint64_t magic_;
  mutable std::mutex mutex_;
  uint64_t generation_ = 0;
  std::unordered_map<uint64_t, std::shared_ptr<Object>> live_;
};

HandleRegistry<vkflow::Engine>& engines() {
  static HandleRegistry<vkflow::Engine> registry(0xE61);
  return registry;
}
HandleRegistry<vkflow::Session>& sessions() {
  static HandleRegistry<vkflow::Session> registry(0x5E5);
  return registry;
}

uint64_t id_of(const void* handle) {
  return static_cast<uint64_t>(reinterpret_cast<uintptr_t>(handle));
}
template <class Handle>
Handle handle_of(uint64_t id) {
  return reinterpret_cast<Handle>(static_cast<uintptr_t>(id));
}

static_assert(sizeof(uintptr_t) >= sizeof(uint64_t), "handles are 64-bit numbers");

using vkflow::ErrorCode;

static_assert(int(ErrorCode::kInvalidArgument) + 1 == VKFLOW_ERROR_INVALID_ARGUMENT);
static_assert(int(ErrorCode::kNoVulkan) + 1 == VKFLOW_ERROR_NO_VULKAN);
static_assert(int(ErrorCode::kNoDevice) + 1 == VKFLOW_ERROR_NO_DEVICE);
static_assert(int(ErrorCode::kNoComputeQueue) + 1 == VKFLOW_ERROR_NO_COMPUTE_QUEUE);
static_assert(int(ErrorCode::kOutOfDeviceMemory) + 1 == VKFLOW_ERROR_OUT_OF_DEVICE_MEMORY);
static_assert(int(ErrorCode::kOutOfHostMemory) + 1 == VKFLOW_ERROR_OUT_OF_HOST_MEMORY);
static_assert(int(ErrorCode::kDeviceLost) + 1 == VKFLOW_ERROR_DEVICE_LOST);
static_assert(int(ErrorCode::kTooLarge) + 1 == VKFLOW_ERROR_TOO_LARGE);
static_assert(int(ErrorCode::kIo) + 1 == VKFLOW_ERROR_IO);
static_assert(int(ErrorCode::kFormat) + 1 == VKFLOW_ERROR_FORMAT);
static_assert(int(ErrorCode::kUnsupported) + 1 == VKFLOW_ERROR_UNSUPPORTED);
static_assert(int(ErrorCode::kValidation) + 1 == VKFLOW_ERROR_VALIDATION);
static_assert(int(ErrorCode::kInternal) + 1 == VKFLOW_ERROR_INTERNAL);
static_assert(int(ErrorCode::kTimeout) + 1 == VKFLOW_ERROR_TIMEOUT);
static_assert(int(ErrorCode::kBusy) + 1 == VKFLOW_ERROR_BUSY);
static_assert(int(ErrorCode::kInvalidHandle) + 1 == VKFLOW_ERROR_INVALID_HANDLE);
static_assert(int(ErrorCode::kNonFinite) + 1 == VKFLOW_ERROR_NON_FINITE);

using vkflow::ErrorHint;

static_assert(int(ErrorHint::kNone) == VKFLOW_HINT_NONE);
static_assert(int(ErrorHint::kUseOnTheFlyCorrelation) == VKFLOW_HINT_USE_ON_THE_FLY_CORRELATION);
static_assert(int(ErrorHint::kPassWeights) == VKFLOW_HINT_PASS_WEIGHTS);
static_assert(int(ErrorHint::kConvertCheckpoint) == VKFLOW_HINT_CONVERT_CHECKPOINT);
static_assert(vkflow::kMinImageSide == VKFLOW_MIN_IMAGE_SIDE);

thread_local std::string last_error;
thread_local ErrorHint last_hint = ErrorHint::kNone;

vkflow_status report(const vkflow::Error& error) {
  last_hint = error.hint;
  try {
    last_error = error.message;
  } catch (...) {
    last_error.clear();  // out of memory for the message itself: the code still tells
  }
  return static_cast<vkflow_status>(int(error.code) + 1);
}

vkflow_status report(const vkflow::Status& status) {
  return status.ok() ? VKFLOW_OK : report(status.error());
}

void require(const void* pointer, const char* what) {
  if (!pointer) vkflow::fail(ErrorCode::kInvalidArgument, std::string(what) + " is NULL");
}

// Reads a caller's options struct of any version: the fields it has, defaults for the rest.
template <class T>
T read_struct(const T* given, T defaults) {
  if (!given) return defaults;
  if (given->struct_size < sizeof(uint32_t))
    vkflow::fail(ErrorCode::kInvalidArgument,
                 "struct_size is not set (use the *_init function or sizeof)");
  std::memcpy(&defaults, given, std::min<size_t>(given->struct_size, sizeof(T)));
  defaults.struct_size = sizeof(T);
  return defaults;
}

// Fills a caller's result struct of any version: as many bytes as its struct_size says (an
// older, shorter struct gets the fields it has), and struct_size then says how many were set.
template <class T>
void write_struct(T* out, const T& full, const char* name) {
  require(out, name);
  if (out->struct_size < sizeof(uint32_t))
    vkflow::fail(ErrorCode::kInvalidArgument, std::string(name) + "->struct_size is not set");
  const uint32_t size = std::min<uint32_t>(out->struct_size, sizeof(T));
  std::memcpy(out, &full, size);
  out->struct_size = size;
}

// Copies `text` into a fixed C array, truncated to fit and always NUL-terminated.
template <size_t N>
void copy_text(char (&destination)[N], const std::string& text) {
  const size_t n = std::min(text.size(), N - 1);
  std::memcpy(destination, text.data(), n);
  destination[n] = '\0';
}

vkflow_device_info to_c(const vkflow::DeviceDescription& d) {
  vkflow_device_info info{};
  info.struct_size = sizeof info;
  info.index = d.index;
  copy_text(info.name, d.name);
  copy_text(info.uuid, d.uuid);
  info.type = static_cast<int32_t>(d.type);
  info.is_cpu = d.is_cpu ? 1 : 0;
  info.api_version = d.api_version;
  info.driver_version = d.driver_version;
  info.max_storage_buffer_bytes = d.max_storage_buffer_bytes;
  info.max_texel_buffer_elements = d.max_texel_buffer_elements;
  info.max_memory_allocation_bytes = d.max_memory_allocation_bytes;
  info.device_memory_bytes = d.device_memory_bytes;
  info.max_compute_shared_memory_bytes = d.max_compute_shared_memory_bytes;
  info.subgroup_size = d.subgroup_size;
  info.timestamps_supported = d.timestamps_supported ? 1 : 0;
  info.storage_16bit = d.storage_16bit ? 1 : 0;
  copy_text(info.driver_name, d.driver_name);
  copy_text(info.driver_info, d.driver_info);
  return info;
}

vkflow_engine_options default_engine_options() {
  vkflow_engine_options o{};
  vkflow_engine_options_init(&o);
  return o;
}
vkflow_estimate_options default_estimate_options() {
  vkflow_estimate_options o{};
  vkflow_estimate_options_init(&o);
  return o;
}
vkflow_external_device default_external_device() {
  vkflow_external_device d{};
  vkflow_external_device_init(&d);
  return d;
}

vkflow::EngineOptions to_cpp(const vkflow_engine_options& o) {
  vkflow::EngineOptions out;
  out.device = o.device ? o.device : "";
  out.validation = o.validation != 0;
  out.device_memory_budget = o.device_memory_budget;
  out.fence_timeout_ms = o.fence_timeout_ms;
  if (o.expected_architecture == VKFLOW_ARCHITECTURE_LARGE)
    out.expected_architecture = vkflow::Architecture::kLarge;
  else if (o.expected_architecture == VKFLOW_ARCHITECTURE_SMALL)
    out.expected_architecture = vkflow::Architecture::kSmall;
  else if (o.expected_architecture != VKFLOW_ARCHITECTURE_ANY)
    vkflow::fail(ErrorCode::kInvalidArgument, "unknown expected_architecture");
  if (o.precision == VKFLOW_PRECISION_FP16)
    out.precision = vkflow::Precision::kFp16;
  else if (o.precision != VKFLOW_PRECISION_FP32)
    vkflow::fail(ErrorCode::kInvalidArgument, "unknown precision");
  return out;
}

vkflow::ExternalDevice to_cpp(const vkflow_external_device& d) {
  vkflow::ExternalDevice out;
  out.instance = d.instance;
  out.physical_device = d.physical_device;
  out.device = d.device;
  out.queue_family = d.queue_family;
  out.queue = d.queue;
  out.storage_16bit_enabled = d.storage_16bit_enabled != 0;
  if (d.lock_queue) out.lock_queue = [fn = d.lock_queue, user = d.user_data] { fn(user); };
  if (d.unlock_queue) out.unlock_queue = [fn = d.unlock_queue, user = d.user_data] { fn(user); };
  return out;
}

vkflow::EstimateOptions to_cpp(const vkflow_estimate_options& o) {
  vkflow::EstimateOptions out;
  out.iterations = o.iterations;
  switch (o.correlation) {
    case VKFLOW_CORRELATION_AUTO:
      out.correlation = vkflow::CorrelationMode::kAuto;
      break;
    case VKFLOW_CORRELATION_VOLUME:
      out.correlation = vkflow::CorrelationMode::kVolume;
      break;
    case VKFLOW_CORRELATION_ON_THE_FLY:
      out.correlation = vkflow::CorrelationMode::kOnTheFly;
      break;
    default:
      vkflow::fail(ErrorCode::kInvalidArgument, "unknown correlation mode");
  }
  switch (o.padding) {
    case VKFLOW_PADDING_CENTERED:
      out.padding = vkflow::PaddingMode::kCentered;
      break;
    case VKFLOW_PADDING_KITTI_BOTTOM:
      out.padding = vkflow::PaddingMode::kKittiBottom;
      break;
    default:
      vkflow::fail(ErrorCode::kInvalidArgument, "unknown padding mode");
  }
  switch (o.resolution) {
    case VKFLOW_RESOLUTION_FULL:
      out.resolution = vkflow::OutputResolution::kFull;
      break;
    case VKFLOW_RESOLUTION_LOW:
      out.resolution = vkflow::OutputResolution::kLow;
      break;
    default:
      vkflow::fail(ErrorCode::kInvalidArgument, "unknown output resolution");
  }
  out.warm_start = o.warm_start != 0;
  return out;
}

static_assert(int(vkflow::PixelFormat::kRgb8) == VKFLOW_PIXEL_RGB8 &&
              int(vkflow::PixelFormat::kBgr8) == VKFLOW_PIXEL_BGR8 &&
              int(vkflow::PixelFormat::kGray8) == VKFLOW_PIXEL_GRAY8 &&
              int(vkflow::PixelFormat::kRgb16) == VKFLOW_PIXEL_RGB16 &&
              int(vkflow::PixelFormat::kGray16) == VKFLOW_PIXEL_GRAY16 &&
              int(vkflow::PixelFormat::kNv12) == VKFLOW_PIXEL_NV12 &&
              int(vkflow::PixelFormat::kBgr16) == VKFLOW_PIXEL_BGR16);
vkflow::PixelFormat to_format(int32_t format) {
  // The C values equal the C++ ones (checked at compile time below).
  const auto cpp = static_cast<vkflow::PixelFormat>(format);
  if (!vkflow::is_known(cpp))
    vkflow::fail(ErrorCode::kInvalidArgument, "unknown pixel format " + std::to_string(format));
  return cpp;
}

vkflow::ImageView to_cpp(const vkflow_image& im) {
  return {im.data, im.width, im.height, im.row_stride, to_format(im.format)};
}
vkflow::DeviceImage to_cpp(const vkflow_device_image& im) {
  return {im.buffer, im.offset, im.width, im.height, im.row_stride, to_format(im.format)};
}

// The object behind a live handle; kInvalidHandle for a destroyed or made-up one.
template <class Object>
std::shared_ptr<Object> live(HandleRegistry<Object>& registry, const void* handle, const char* kind,
                             const char* creator) {
  require(handle, kind);
  auto found = registry.find(id_of(handle));
  if (!found)
    vkflow::fail(ErrorCode::kInvalidHandle, std::string(kind) +
                                                " is not a live handle (destroyed, or never "
                                                "returned by " +
                                                creator + ")");
  return found;
}
std::shared_ptr<vkflow::Engine> live(vkflow_engine engine) {
  return live(engines(), engine, "engine", "vkflow_engine_create_*");
}
std::shared_ptr<vkflow::Session> live(vkflow_session session) {
  return live(sessions(), session, "session", "vkflow_session_create");
}

template <class Fn>
vkflow_status guarded(Fn&& fn) {
  return report(vkflow::capture(std::forward<Fn>(fn)));
}

// What an engine is created from: a weights file, its bytes, or the default model's file.
struct WeightsSource {
  const char* path = nullptr;
  std::span<const uint8_t> bytes;
  bool default_model = false;
};

vkflow_status create_engine(const WeightsSource& source, const vkflow_engine_options* options,
                            vkflow_engine* engine) {
  return guarded([&] {
    require(engine, "engine");
    *engine = nullptr;
    const vkflow_engine_options o = read_struct(options, default_engine_options());
    const vkflow::EngineOptions cpp = to_cpp(o);
    const bool from_file = source.default_model || source.path;
    const std::filesystem::path file = source.default_model
                                           ? vkflow::unwrap(vkflow::Engine::default_weights_path())
                                       : source.path ? std::filesystem::path(source.path)
                                                     : std::filesystem::path();
    vkflow::Result<std::shared_ptr<vkflow::Engine>> created =
        vkflow::Error{ErrorCode::kInternal, ""};
    if (o.external_device) {
      const vkflow::ExternalDevice device =
          to_cpp(read_struct(o.external_device, default_external_device()));
      created = from_file ? vkflow::Engine::create(file, device, cpp)
                          : vkflow::Engine::create(source.bytes, device, cpp);
    } else {
      created =
          from_file ? vkflow::Engine::create(file, cpp) : vkflow::Engine::create(source.bytes, cpp);
    }
    *engine = handle_of<vkflow_engine>(engines().add(vkflow::unwrap(std::move(created))));
  });
}

vkflow::FlowView to_cpp(const vkflow_flow_buffer& out) {
  return {out.data, out.width, out.height, out.row_stride_floats};
}
vkflow::DeviceFlowView to_cpp(const vkflow_device_flow_buffer& out) {
  return {out.buffer, out.offset, out.size, out.width, out.height};
}

// Every estimate_* entry point: host or device images in, caller memory or a device buffer out.
template <class Image, class Output>
vkflow_status estimate(vkflow_session session, const Image* image1, const Image* image2,
                       const vkflow_estimate_options* options, const Output* out) {
  return guarded([&] {
    const std::shared_ptr<vkflow::Session> live_session = live(session);
    require(image1, "image1");
    require(image2, "image2");
    require(out, "out");
    const vkflow::EstimateOptions o = to_cpp(read_struct(options, default_estimate_options()));
    vkflow::unwrap(live_session->estimate_into(to_cpp(*image1), to_cpp(*image2), o, to_cpp(*out)));
  });
}

template <class CImage>
vkflow_status estimate_both(vkflow_session session, const CImage* image1, const CImage* image2,
                            const vkflow_estimate_options* options,
                            const vkflow_consistency_options* consistency,
                            const vkflow_flow_buffer* forward, const vkflow_flow_buffer* backward,
                            uint8_t* consistent) {
  return guarded([&] {
    const std::shared_ptr<vkflow::Session> live_session = live(session);
    require(image1, "image1");
    require(image2, "image2");
    require(forward, "forward");
    require(backward, "backward");
    const vkflow::EstimateOptions o = to_cpp(read_struct(options, default_estimate_options()));
    vkflow_consistency_options thresholds{sizeof(vkflow_consistency_options), 0.01f, 0.5f};
    thresholds = read_struct(consistency, thresholds);
    const vkflow::BidirectionalFlow both = vkflow::unwrap(live_session->estimate_bidirectional(
        to_cpp(*image1), to_cpp(*image2), o, {thresholds.alpha, thresholds.beta}));
    // Into the caller's memory, which must have the result's size.
    for (const auto& [flow, out] :
         {std::pair{&both.forward, forward}, {&both.backward, backward}}) {
      if (!out->data || out->width != flow->width || out->height != flow->height)
        vkflow::fail(ErrorCode::kInvalidArgument,
                     "output flow is " + std::to_string(out->width) + "x" +
                         std::to_string(out->height) + " but this call produces " +
                         std::to_string(flow->width) + "x" + std::to_string(flow->height));
      const size_t row = size_t(flow->width) * 2;
      const size_t stride = out->row_stride_floats ? out->row_stride_floats : row;
      if (stride < row) vkflow::fail(ErrorCode::kInvalidArgument, "output row stride too small");
      for (int y = 0; y < flow->height; ++y)
        std::memcpy(out->data + y * stride, flow->uv.data() + y * row, row * sizeof(float));
    }
    if (consistent) {
      if (both.consistent.empty())
        vkflow::fail(ErrorCode::kInvalidArgument, "there is no consistency mask at low resolution");
      std::memcpy(consistent, both.consistent.data(), both.consistent.size());
    }
  });
}

}  // namespace

extern "C" {

void vkflow_version(int* major, int* minor, int* patch) {
  const vkflow::Version v = vkflow::version();
  if (major) *major = v.major;
  if (minor) *minor = v.minor;
  if (patch) *patch = v.patch;
}

const char* vkflow_version_string(void) {
  return vkflow::version_string();
}

const char* vkflow_last_error_message(void) {
  return last_error.c_str();
}

int32_t vkflow_last_error_hint(void) {
  return static_cast<int32_t>(last_hint);
}

const char* vkflow_status_string(vkflow_status status) {
  if (status == VKFLOW_OK) return "ok";
  if (status < VKFLOW_ERROR_INVALID_ARGUMENT || status > VKFLOW_ERROR_NON_FINITE)
    return "unknown status";
  return vkflow::to_string(static_cast<ErrorCode>(int(status) - 1));
}

void vkflow_engine_options_init(vkflow_engine_options* options) {
  if (!options) return;
  *options = vkflow_engine_options{};
  options->struct_size = sizeof(vkflow_engine_options);
}

void vkflow_estimate_options_init(vkflow_estimate_options* options) {
  if (!options) return;
  *options = vkflow_estimate_options{};
  options->struct_size = sizeof(vkflow_estimate_options);
  options->iterations = vkflow::EstimateOptions{}.iterations;
}

void vkflow_external_device_init(vkflow_external_device* device) {
  if (!device) return;
  *device = vkflow_external_device{};
  device->struct_size = sizeof(vkflow_external_device);
}

vkflow_status vkflow_engine_create_from_file(const char* path, const vkflow_engine_options* options,
                                             vkflow_engine* engine) {
  if (!path) return report(vkflow::Error{ErrorCode::kInvalidArgument, "path is NULL"});
  return create_engine({.path = path}, options, engine);
}

vkflow_status vkflow_engine_create_from_memory(const void* bytes, size_t size,
                                               const vkflow_engine_options* options,
                                               vkflow_engine* engine) {
  if (!bytes && size) return report(vkflow::Error{ErrorCode::kInvalidArgument, "bytes is NULL"});
  return create_engine({.bytes = std::span(static_cast<const uint8_t*>(bytes), size)}, options,
                       engine);
}

vkflow_status vkflow_engine_create_default(const vkflow_engine_options* options,
                                           vkflow_engine* engine) {
  return create_engine({.default_model = true}, options, engine);
}

void vkflow_engine_destroy(vkflow_engine engine) {
  if (engine) engines().remove(id_of(engine));  // a stale or unknown handle is ignored
}

int32_t vkflow_engine_architecture(vkflow_engine engine) {
  const auto found = engine ? engines().find(id_of(engine)) : nullptr;
  if (!found) return VKFLOW_ARCHITECTURE_ANY;
  return found->architecture() == vkflow::Architecture::kLarge ? VKFLOW_ARCHITECTURE_LARGE
                                                               : VKFLOW_ARCHITECTURE_SMALL;
}

const char* vkflow_engine_device_name(vkflow_engine engine) {
  const auto found = engine ? engines().find(id_of(engine)) : nullptr;
  return found ? found->device().name.c_str() : "";  // the engine's own storage
}

vkflow_status vkflow_device_count(uint32_t* count) {
  return guarded([&] {
    require(count, "count");
    *count = static_cast<uint32_t>(vkflow::unwrap(vkflow::list_devices()).size());
  });
}

vkflow_status vkflow_get_device_info(uint32_t index, vkflow_device_info* info) {
  return guarded([&] {
    require(info, "info");
    const std::vector<vkflow::DeviceDescription> devices = vkflow::unwrap(vkflow::list_devices());
    if (index >= devices.size())
      vkflow::fail(ErrorCode::kInvalidArgument, "there is no device " + std::to_string(index) +
                                                    " (the loader reports " +
                                                    std::to_string(devices.size()) + ")");
    write_struct(info, to_c(devices[index]), "info");
  });
}

vkflow_status vkflow_engine_get_device_info(vkflow_engine engine, vkflow_device_info* info) {
  return guarded([&] {
    const std::shared_ptr<vkflow::Engine> live_engine = live(engine);
    write_struct(info, to_c(live_engine->device()), "info");
  });
}

vkflow_status vkflow_engine_get_memory_stats(vkflow_engine engine, vkflow_memory_stats* stats) {
  return guarded([&] {
    const std::shared_ptr<vkflow::Engine> live_engine = live(engine);
    const vkflow::DeviceMemoryStats m = live_engine->memory_stats();
    const vkflow_memory_stats full{sizeof(vkflow_memory_stats), m.reserved_bytes, m.live_bytes,
                                   m.peak_live_bytes, m.allocations};
    write_struct(stats, full, "stats");
  });
}

vkflow_status vkflow_engine_get_vulkan_handles(vkflow_engine engine,
                                               vkflow_vulkan_handles* handles) {
  return guarded([&] {
    const std::shared_ptr<vkflow::Engine> live_engine = live(engine);
    const vkflow::VulkanHandles h = live_engine->vulkan_handles();
    const vkflow_vulkan_handles full{sizeof(vkflow_vulkan_handles), h.instance, h.physical_device,
                                     h.device, h.queue_family};
    write_struct(handles, full, "handles");
  });
}

vkflow_status vkflow_session_create(vkflow_engine engine, vkflow_session* session) {
  return guarded([&] {
    require(session, "session");
    *session = nullptr;
    const std::shared_ptr<vkflow::Engine> live_engine = live(engine);
    std::shared_ptr<vkflow::Session> created = vkflow::unwrap(live_engine->create_session());
    *session = handle_of<vkflow_session>(sessions().add(std::move(created)));
  });
}

void vkflow_session_destroy(vkflow_session session) {
  if (session) sessions().remove(id_of(session));  // a stale or unknown handle is ignored
}

vkflow_status vkflow_session_estimate(vkflow_session session, const vkflow_image* image1,
                                      const vkflow_image* image2,
                                      const vkflow_estimate_options* options,
                                      const vkflow_flow_buffer* out) {
  return estimate(session, image1, image2, options, out);
}

vkflow_status vkflow_session_estimate_device(vkflow_session session,
                                             const vkflow_device_image* image1,
                                             const vkflow_device_image* image2,
                                             const vkflow_estimate_options* options,
                                             const vkflow_flow_buffer* out) {
  return estimate(session, image1, image2, options, out);
}

vkflow_status vkflow_session_estimate_to_device(vkflow_session session, const vkflow_image* image1,
                                                const vkflow_image* image2,
                                                const vkflow_estimate_options* options,
                                                const vkflow_device_flow_buffer* out) {
  return estimate(session, image1, image2, options, out);
}

vkflow_status vkflow_session_estimate_device_to_device(vkflow_session session,
                                                       const vkflow_device_image* image1,
                                                       const vkflow_device_image* image2,
                                                       const vkflow_estimate_options* options,
                                                       const vkflow_device_flow_buffer* out) {
  return estimate(session, image1, image2, options, out);
}

vkflow_status vkflow_session_estimate_bidirectional(
    vkflow_session session, const vkflow_image* image1, const vkflow_image* image2,
    const vkflow_estimate_options* options, const vkflow_consistency_options* consistency,
    const vkflow_flow_buffer* forward, const vkflow_flow_buffer* backward, uint8_t* consistent) {
  return estimate_both(session, image1, image2, options, consistency, forward, backward,
                       consistent);
}

vkflow_status vkflow_session_estimate_bidirectional_device(
    vkflow_session session, const vkflow_device_image* image1, const vkflow_device_image* image2,
    const vkflow_estimate_options* options, const vkflow_consistency_options* consistency,
    const vkflow_flow_buffer* forward, const vkflow_flow_buffer* backward, uint8_t* consistent) {
  return estimate_both(session, image1, image2, options, consistency, forward, backward,
                       consistent);
}

void vkflow_session_reset_warm_start(vkflow_session session) {
  const auto found = session ? sessions().find(id_of(session)) : nullptr;
  if (found) found->reset_warm_start();
}

vkflow_status vkflow_session_get_stats(vkflow_session session, vkflow_session_stats* stats) {
  return guarded([&] {
    const std::shared_ptr<vkflow::Session> live_session = live(session);
    const vkflow::SessionStats s = live_session->stats();
    const vkflow_session_stats full{sizeof(vkflow_session_stats), s.frames, s.device_allocations,
                                    s.buffers_created, s.recordings};
    write_struct(stats, full, "stats");
  });
}

vkflow_status vkflow_session_get_timings(vkflow_session session, vkflow_stage_time* stages,
                                         uint32_t capacity, uint32_t* count) {
  return guarded([&] {
    const std::shared_ptr<vkflow::Session> live_session = live(session);
    require(count, "count");
    if (capacity > 0) require(stages, "stages");
    const std::vector<vkflow::StageTime> timings = live_session->last_timings();
    const size_t copied = std::min<size_t>(capacity, timings.size());
    for (size_t i = 0; i < copied; ++i) {
      copy_text(stages[i].label, timings[i].label);
      stages[i].milliseconds = timings[i].milliseconds;
    }
    *count = static_cast<uint32_t>(timings.size());
  });
}

}  // extern "C"
