#include "runtime/context.hpp"

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <optional>
#include <sstream>

#include "runtime/memory.hpp"
#include "runtime/pipeline.hpp"
#include "runtime/vk_check.hpp"

namespace vkflow::rt {
namespace {

constexpr const char* kValidationLayer = "VK_LAYER_KHRONOS_validation";

bool env_flag(const char* name) {
  const char* v = std::getenv(name);
  return v && *v && std::string(v) != "0";
}

// The environment variable `name` as a whole number, if it is set; anything else in it is an
// error naming it and what it should count.
std::optional<uint64_t> env_count(const char* name, const char* unit) {
  const char* env = std::getenv(name);
  if (!env || !*env) return std::nullopt;
  const std::string text(env);
  const bool digits = text.size() <= 12 && std::all_of(text.begin(), text.end(), [](char c) {
                        return std::isdigit(static_cast<unsigned char>(c));
                      });
  if (!digits)
    fail(ErrorCode::kInvalidArgument,
         std::string(name) + " is '" + text + "', not a number of " + unit);
  return std::stoull(text);
}

// The fence timeout: VKFLOW_FENCE_TIMEOUT_MS, else the option, else the default.
uint64_t resolve_fence_timeout_ms(uint64_t option) {
  const uint64_t ms = env_count("VKFLOW_FENCE_TIMEOUT_MS", "milliseconds").value_or(option);
  return ms == 0 ? kDefaultFenceTimeoutMs : ms;
}

// VKFLOW_MAX_TEXEL_ELEMENTS caps the texel buffer limit the kernels plan with: the storage-
// buffer variants then run as on a device with a small limit (Mali's is 65536).
uint64_t texel_limit(uint64_t device) {
  return std::min(device, env_count("VKFLOW_MAX_TEXEL_ELEMENTS", "texels").value_or(device));
}

std::string hex_uuid(const uint8_t* bytes) {
  std::string s;
  char buf[3];
  for (uint32_t i = 0; i < VK_UUID_SIZE; ++i) {
    std::snprintf(buf, sizeof buf, "%02x", bytes[i]);
    s += buf;
  }
  return s;
}

std::string normalise_uuid(std::string s) {
  std::string out;
  for (char c : s)
    if (c != '-') out += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

const char* type_name(VkPhysicalDeviceType t) {
  switch (t) {
    case VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU:
      return "discrete GPU";
    case VK_PHYSICAL_DEVICE_TYPE_INTEGRATED_GPU:
      return "integrated GPU";
    case VK_PHYSICAL_DEVICE_TYPE_VIRTUAL_GPU:
      return "virtual GPU";
    case VK_PHYSICAL_DEVICE_TYPE_CPU:
      return "CPU";
    default:
      return "other";
  }
}

int type_preference(VkPhysicalDeviceType t) {
  switch (t) {
    case VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU:
      return 0;
    case VK_PHYSICAL_DEVICE_TYPE_INTEGRATED_GPU:
      return 1;
    case VK_PHYSICAL_DEVICE_TYPE_VIRTUAL_GPU:
      return 2;
    case VK_PHYSICAL_DEVICE_TYPE_CPU:
      return 3;
    default:
      return 4;
  }
}

DeviceInfo query_info(VkPhysicalDevice pd, uint32_t index) {
  VkPhysicalDeviceProperties base{};
  vkGetPhysicalDeviceProperties(pd, &base);
  VkPhysicalDeviceDriverProperties driver{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_DRIVER_PROPERTIES};
  VkPhysicalDeviceIDProperties id{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_ID_PROPERTIES};
  if (base.apiVersion >= VK_API_VERSION_1_2) id.pNext = &driver;  // core from 1.2 on
  VkPhysicalDeviceSubgroupProperties subgroup{
      VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_SUBGROUP_PROPERTIES};
  subgroup.pNext = &id;
  VkPhysicalDeviceMaintenance3Properties maint3{
      VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_MAINTENANCE_3_PROPERTIES};
  maint3.pNext = &subgroup;
  VkPhysicalDeviceProperties2 props{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_PROPERTIES_2};
  props.pNext = &maint3;
  vkGetPhysicalDeviceProperties2(pd, &props);
  const auto& p = props.properties;

  DeviceInfo info;
  info.index = index;
  info.name = p.deviceName;
  info.uuid = hex_uuid(id.deviceUUID);
  if (base.apiVersion >= VK_API_VERSION_1_2) {
    info.driver_name = driver.driverName;
    info.driver_info = driver.driverInfo;
  }
  info.vendor_id = p.vendorID;
  info.device_id = p.deviceID;
  std::copy(std::begin(p.pipelineCacheUUID), std::end(p.pipelineCacheUUID),
            info.pipeline_cache_uuid.begin());
  info.type = p.deviceType;
  info.is_cpu = p.deviceType == VK_PHYSICAL_DEVICE_TYPE_CPU;
  info.api_version = p.apiVersion;
  info.driver_version = p.driverVersion;
  info.max_storage_buffer_range = p.limits.maxStorageBufferRange;
  info.min_storage_buffer_offset_alignment = p.limits.minStorageBufferOffsetAlignment;
  info.max_texel_buffer_elements = texel_limit(p.limits.maxTexelBufferElements);
  info.max_memory_allocation_size = maint3.maxMemoryAllocationSize;
  info.max_compute_shared_memory = p.limits.maxComputeSharedMemorySize;
  info.max_workgroup_invocations = p.limits.maxComputeWorkGroupInvocations;
  for (int i = 0; i < 3; ++i) info.max_workgroup_count[i] = p.limits.maxComputeWorkGroupCount[i];
  info.max_push_constants_size = p.limits.maxPushConstantsSize;
  info.subgroup_size = subgroup.subgroupSize;
  info.subgroup_shuffle = (subgroup.supportedStages & VK_SHADER_STAGE_COMPUTE_BIT) &&
                          (subgroup.supportedOperations & VK_SUBGROUP_FEATURE_SHUFFLE_BIT);
  info.timestamp_period_ns = p.limits.timestampPeriod;

  VkPhysicalDevice16BitStorageFeatures storage16{
      VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_16BIT_STORAGE_FEATURES};
  VkPhysicalDeviceFeatures2 features{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_FEATURES_2};
  features.pNext = &storage16;
  if (p.apiVersion >= VK_API_VERSION_1_1) {  // the feature structure is core from 1.1
    vkGetPhysicalDeviceFeatures2(pd, &features);
    info.storage_16bit = storage16.storageBuffer16BitAccess == VK_TRUE;
  }

  VkPhysicalDeviceMemoryProperties mem;
  vkGetPhysicalDeviceMemoryProperties(pd, &mem);
  for (uint32_t h = 0; h < mem.memoryHeapCount; ++h) {
    const bool local = mem.memoryHeaps[h].flags & VK_MEMORY_HEAP_DEVICE_LOCAL_BIT;
    info.memory_heaps.push_back({mem.memoryHeaps[h].size, local});
    if (local)
      info.device_local_heap_bytes =
          std::max<uint64_t>(info.device_local_heap_bytes, mem.memoryHeaps[h].size);
  }

  uint32_t family_count = 0;
  vkGetPhysicalDeviceQueueFamilyProperties(pd, &family_count, nullptr);
  std::vector<VkQueueFamilyProperties> families(family_count);
  vkGetPhysicalDeviceQueueFamilyProperties(pd, &family_count, families.data());
  for (const auto& f : families)
    if ((f.queueFlags & VK_QUEUE_COMPUTE_BIT) && f.timestampValidBits > 0)
      info.timestamps_supported = true;
  return info;
}

struct InstanceHandle {
  VkInstance instance = VK_NULL_HANDLE;
  ~InstanceHandle() {
    if (instance) vkDestroyInstance(instance, nullptr);
  }
};

bool layer_available(const char* name) {
  uint32_t count = 0;
  if (vkEnumerateInstanceLayerProperties(&count, nullptr) != VK_SUCCESS) return false;
  std::vector<VkLayerProperties> layers(count);
  vkEnumerateInstanceLayerProperties(&count, layers.data());
  return std::any_of(layers.begin(), layers.end(), [&](const VkLayerProperties& l) {
    return std::strcmp(l.layerName, name) == 0;
  });
}

VKAPI_ATTR VkBool32 VKAPI_CALL on_validation_message(
    VkDebugUtilsMessageSeverityFlagBitsEXT severity, VkDebugUtilsMessageTypeFlagsEXT,
    const VkDebugUtilsMessengerCallbackDataEXT* data, void* user);

// Sends a message through the same callback the layer calls (fault injection only).
void emit_validation_message(Context* context, const char* text) {
  VkDebugUtilsMessengerCallbackDataEXT data{
      VK_STRUCTURE_TYPE_DEBUG_UTILS_MESSENGER_CALLBACK_DATA_EXT};
  data.pMessageIdName = "VKFLOW-fault-injection";
  data.pMessage = text;
  on_validation_message(VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT,
                        VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT, &data, context);
}

VKAPI_ATTR VkBool32 VKAPI_CALL on_validation_message(
    VkDebugUtilsMessageSeverityFlagBitsEXT severity, VkDebugUtilsMessageTypeFlagsEXT,
    const VkDebugUtilsMessengerCallbackDataEXT* data, void* user) {
  if (severity >= VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT) {
    static_cast<Context*>(user)->record_validation_message(data && data->pMessage ? data->pMessage
                                                                                  : "(no text)");
  }
  return VK_FALSE;
}

VkInstance create_instance(bool validation) {
  VkApplicationInfo app{VK_STRUCTURE_TYPE_APPLICATION_INFO};
  app.pApplicationName = "vkflow";
  app.pEngineName = "vkflow";
  app.apiVersion = VK_API_VERSION_1_2;

  std::vector<const char*> layers, extensions;
  if (validation) {
    if (!layer_available(kValidationLayer))
      fail(ErrorCode::kUnsupported,
           "validation was requested but VK_LAYER_KHRONOS_validation is not installed "
           "(Debian package vulkan-validationlayers)");
    layers.push_back(kValidationLayer);
    extensions.push_back(VK_EXT_DEBUG_UTILS_EXTENSION_NAME);
  }
  // Synchronization validation too: a missing barrier gives plausible flow on one driver and
  // garbage on another, so it must be an error wherever validation runs.
  const VkValidationFeatureEnableEXT enables[] = {
      VK_VALIDATION_FEATURE_ENABLE_SYNCHRONIZATION_VALIDATION_EXT};
  VkValidationFeaturesEXT features{VK_STRUCTURE_TYPE_VALIDATION_FEATURES_EXT};
  features.enabledValidationFeatureCount = 1;
  features.pEnabledValidationFeatures = enables;
  VkInstanceCreateInfo ci{VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO};
  if (validation) ci.pNext = &features;
  ci.pApplicationInfo = &app;
  ci.enabledLayerCount = static_cast<uint32_t>(layers.size());
  ci.ppEnabledLayerNames = layers.data();
  ci.enabledExtensionCount = static_cast<uint32_t>(extensions.size());
  ci.ppEnabledExtensionNames = extensions.data();
  VkInstance instance = VK_NULL_HANDLE;
  VkResult r = vkCreateInstance(&ci, nullptr, &instance);
  if (r == VK_ERROR_INCOMPATIBLE_DRIVER || r == VK_ERROR_INITIALIZATION_FAILED)
    fail(ErrorCode::kNoVulkan, std::string("no Vulkan driver could be loaded (vkCreateInstance: ") +
                                   vk_result_name(r) +
                                   "); install one, e.g. mesa-vulkan-drivers for lavapipe");
  vk_check(r, "vkCreateInstance");
  return instance;
}

std::vector<VkPhysicalDevice> physical_devices(VkInstance instance) {
  uint32_t count = 0;
  vk_check(vkEnumeratePhysicalDevices(instance, &count, nullptr), "vkEnumeratePhysicalDevices");
  std::vector<VkPhysicalDevice> devices(count);
  vk_check(vkEnumeratePhysicalDevices(instance, &count, devices.data()),
           "vkEnumeratePhysicalDevices");
  devices.resize(count);
  return devices;
}

std::optional<uint32_t> compute_queue_family(VkPhysicalDevice pd) {
  uint32_t count = 0;
  vkGetPhysicalDeviceQueueFamilyProperties(pd, &count, nullptr);
  std::vector<VkQueueFamilyProperties> families(count);
  vkGetPhysicalDeviceQueueFamilyProperties(pd, &count, families.data());
  // Prefer a compute-only family (async compute on real GPUs), else any with compute.
  std::optional<uint32_t> any;
  for (uint32_t i = 0; i < count; ++i) {
    if (!(families[i].queueFlags & VK_QUEUE_COMPUTE_BIT)) continue;
    if (!(families[i].queueFlags & VK_QUEUE_GRAPHICS_BIT)) return i;
    if (!any) any = i;
  }
  return any;
}

uint32_t choose_device(const std::vector<DeviceInfo>& infos, const std::string& request) {
  if (infos.empty()) fail(ErrorCode::kNoDevice, "the Vulkan loader reports no physical device");
  if (request.empty()) {
    uint32_t best = 0;
    for (uint32_t i = 1; i < infos.size(); ++i)
      if (type_preference(infos[i].type) < type_preference(infos[best].type)) best = i;
    return best;
  }
  bool numeric = std::all_of(request.begin(), request.end(),
                             [](char c) { return std::isdigit(static_cast<unsigned char>(c)); });
  if (numeric && request.size() < 6) {
    unsigned long idx = std::stoul(request);
    if (idx >= infos.size())
      fail(ErrorCode::kNoDevice, "device index " + request + " requested but only " +
                                     std::to_string(infos.size()) + " device(s) exist");
    return static_cast<uint32_t>(idx);
  }
  const std::string want = normalise_uuid(request);
  for (const auto& info : infos)
    if (info.uuid == want) return info.index;
  std::string names;
  for (const auto& info : infos) names += "\n  " + info.describe();
  fail(ErrorCode::kNoDevice, "no device with UUID " + request + "; available:" + names);
}

}  // namespace

std::string DeviceInfo::describe() const {
  std::ostringstream s;
  s << "[" << index << "] " << name << " (" << type_name(type) << ", uuid " << uuid
    << ", max storage binding " << (max_storage_buffer_range >> 20) << " MiB, shared memory "
    << (max_compute_shared_memory >> 10) << " KiB, subgroup " << subgroup_size << ")";
  return s.str();
}

Result<std::vector<DeviceInfo>> enumerate_devices() {
  return capture([] {
    InstanceHandle handle{create_instance(false)};
    std::vector<DeviceInfo> infos;
    auto devices = physical_devices(handle.instance);
    for (uint32_t i = 0; i < devices.size(); ++i) infos.push_back(query_info(devices[i], i));
    return infos;
  });
}

Result<std::shared_ptr<Context>> Context::create(const ContextOptions& options_in) {
  return capture([&] {
    std::shared_ptr<Context> ctx(new Context());
    ctx->options_ = options_in;
    if (const char* env = std::getenv("VKFLOW_DEVICE"); env && *env) ctx->options_.device = env;
    if (env_flag("VKFLOW_VALIDATION")) ctx->options_.validation = true;
    ctx->fence_timeout_ms_ = resolve_fence_timeout_ms(ctx->options_.fence_timeout_ms);
    ctx->owns_handles_ = true;
    ctx->instance_ = create_instance(ctx->options_.validation);

    if (ctx->options_.validation) {
      auto create_messenger = reinterpret_cast<PFN_vkCreateDebugUtilsMessengerEXT>(
          vkGetInstanceProcAddr(ctx->instance_, "vkCreateDebugUtilsMessengerEXT"));
      VkDebugUtilsMessengerCreateInfoEXT mci{
          VK_STRUCTURE_TYPE_DEBUG_UTILS_MESSENGER_CREATE_INFO_EXT};
      mci.messageSeverity = VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT |
                            VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT;
      mci.messageType = VK_DEBUG_UTILS_MESSAGE_TYPE_GENERAL_BIT_EXT |
                        VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT |
                        VK_DEBUG_UTILS_MESSAGE_TYPE_PERFORMANCE_BIT_EXT;
      mci.pfnUserCallback = on_validation_message;
      mci.pUserData = ctx.get();
      if (create_messenger)
        vk_check(create_messenger(ctx->instance_, &mci, nullptr, &ctx->messenger_),
                 "vkCreateDebugUtilsMessengerEXT");
    }

    auto devices = physical_devices(ctx->instance_);
    std::vector<DeviceInfo> infos;
    for (uint32_t i = 0; i < devices.size(); ++i) infos.push_back(query_info(devices[i], i));
    uint32_t chosen = choose_device(infos, ctx->options_.device);
    ctx->physical_device_ = devices[chosen];
    ctx->info_ = infos[chosen];

    auto family = compute_queue_family(ctx->physical_device_);
    if (!family)
      fail(ErrorCode::kNoComputeQueue, "device " + ctx->info_.name + " has no compute queue");
    ctx->queue_family_ = *family;

    float priority = 1.f;
    VkDeviceQueueCreateInfo qci{VK_STRUCTURE_TYPE_DEVICE_QUEUE_CREATE_INFO};
    qci.queueFamilyIndex = ctx->queue_family_;
    qci.queueCount = 1;
    qci.pQueuePriorities = &priority;
    VkPhysicalDevice16BitStorageFeatures storage16{
        VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_16BIT_STORAGE_FEATURES};
    storage16.storageBuffer16BitAccess = ctx->info_.storage_16bit ? VK_TRUE : VK_FALSE;
    VkDeviceCreateInfo dci{VK_STRUCTURE_TYPE_DEVICE_CREATE_INFO};
    dci.pNext = &storage16;
    dci.queueCreateInfoCount = 1;
    dci.pQueueCreateInfos = &qci;
    vk_check(vkCreateDevice(ctx->physical_device_, &dci, nullptr, &ctx->device_), "vkCreateDevice");
    vkGetDeviceQueue(ctx->device_, ctx->queue_family_, 0, &ctx->queue_);
    ctx->init_device_objects();
    return ctx;
  });
}

Result<std::shared_ptr<Context>> Context::create(const ExternalDevice& external,
                                                 const ContextOptions& options) {
  return capture([&] {
    if (!external.instance || !external.physical_device || !external.device || !external.queue)
      fail(ErrorCode::kInvalidArgument,
           "external device: instance, physical device, device and queue must all be given");
    std::shared_ptr<Context> ctx(new Context());
    ctx->options_ = options;
    ctx->fence_timeout_ms_ = resolve_fence_timeout_ms(options.fence_timeout_ms);
    ctx->owns_handles_ = false;
    ctx->instance_ = external.instance;
    ctx->physical_device_ = external.physical_device;
    ctx->device_ = external.device;
    ctx->queue_family_ = external.queue_family;
    ctx->queue_ = external.queue;
    ctx->lock_queue_ = external.lock_queue;
    ctx->unlock_queue_ = external.unlock_queue;
    ctx->info_ = query_info(external.physical_device, 0);
    ctx->info_.storage_16bit = ctx->info_.storage_16bit && external.storage_16bit_enabled;

    uint32_t count = 0;
    vkGetPhysicalDeviceQueueFamilyProperties(external.physical_device, &count, nullptr);
    std::vector<VkQueueFamilyProperties> families(count);
    vkGetPhysicalDeviceQueueFamilyProperties(external.physical_device, &count, families.data());
    if (external.queue_family >= count ||
        !(families[external.queue_family].queueFlags & VK_QUEUE_COMPUTE_BIT))
      fail(ErrorCode::kNoComputeQueue, "external queue family " +
                                           std::to_string(external.queue_family) +
                                           " does not support compute");
    ctx->init_device_objects();
    return ctx;
  });
}

void Context::init_device_objects() {
  vkGetPhysicalDeviceMemoryProperties(physical_device_, &memory_properties_);
  allocator_ = std::make_unique<Allocator>(*this);
  pipelines_ = std::make_unique<PipelineCache>(*this);
}

Context::~Context() {
  settle();
  if (device_) vkDeviceWaitIdle(device_);
  pipelines_.reset();
  allocator_.reset();
  if (!owns_handles_) return;
  if (device_) vkDestroyDevice(device_, nullptr);
  if (messenger_) {
    auto destroy = reinterpret_cast<PFN_vkDestroyDebugUtilsMessengerEXT>(
        vkGetInstanceProcAddr(instance_, "vkDestroyDebugUtilsMessengerEXT"));
    if (destroy) destroy(instance_, messenger_, nullptr);
  }
  if (instance_) vkDestroyInstance(instance_, nullptr);
}

void Context::require_not_lost() const {
  if (lost_.load())
    fail(ErrorCode::kDeviceLost,
         "the Vulkan device was lost earlier and runs no more work; create a new engine");
}

void Context::mark_lost_and_fail(const char* what) {
  lost_.store(true);
  fail(ErrorCode::kDeviceLost,
       std::string("the Vulkan device was lost (") + what +
           ": VK_ERROR_DEVICE_LOST); this engine runs no more work, create a new one");
}

void Context::submit_and_wait(VkCommandBuffer command_buffer, VkFence fence) {
  require_not_lost();
  VkSubmitInfo si{VK_STRUCTURE_TYPE_SUBMIT_INFO};
  si.commandBufferCount = 1;
  si.pCommandBuffers = &command_buffer;
  vk_check(vkResetFences(device_, 1, &fence), "vkResetFences");
  const uint64_t submit_number = submits_.fetch_add(1) + 1;
  {
    std::lock_guard lock(queue_mutex_);
    if (lock_queue_) lock_queue_();
    // An injected loss submits nothing, so nothing can still be running on its account.
    VkResult r = options_.fault_injection.lose_device_at_submit == submit_number
                     ? VK_ERROR_DEVICE_LOST
                     : vkQueueSubmit(queue_, 1, &si, fence);
    if (unlock_queue_) unlock_queue_();
    if (r == VK_ERROR_DEVICE_LOST) mark_lost_and_fail("vkQueueSubmit");
    vk_check(r, "vkQueueSubmit");
  }
  if (options_.validation &&
      options_.fault_injection.validation_message_after_submit == submit_number)
    emit_validation_message(this, "vkflow fault injection: a made-up validation message");
  // A bound, so that a hung dispatch becomes an error rather than a hang.
  const uint64_t wait_number = fence_waits_.fetch_add(1) + 1;
  const bool injected = options_.fault_injection.time_out_fence_wait == wait_number;
  VkResult r =
      injected
          ? VK_TIMEOUT
          : vkWaitForFences(device_, 1, &fence, VK_TRUE,
                            std::min<uint64_t>(fence_timeout_ms_, UINT64_MAX / 1000000) * 1000000);
  if (r == VK_TIMEOUT) {
    {
      std::lock_guard lock(unfinished_mutex_);
      unfinished_.push_back(fence);
      any_unfinished_.store(true);
    }
    fail(ErrorCode::kTimeout, "the device did not finish the submitted work within " +
                                  std::to_string(fence_timeout_ms_) +
                                  " ms (VKFLOW_FENCE_TIMEOUT_MS or the engine's "
                                  "fence_timeout_ms raise the limit)");
  }
  if (r == VK_ERROR_DEVICE_LOST) mark_lost_and_fail("vkWaitForFences");
  vk_check(r, "vkWaitForFences");
}

bool Context::has_unfinished_work() {
  if (!any_unfinished_.load()) return false;
  // Another thread holding the list is settling it, i.e. waiting for that work: unfinished.
  std::unique_lock lock(unfinished_mutex_, std::try_to_lock);
  if (!lock.owns_lock()) return true;
  std::erase_if(unfinished_,
                [&](VkFence f) { return vkGetFenceStatus(device_, f) != VK_NOT_READY; });
  any_unfinished_.store(!unfinished_.empty());
  return !unfinished_.empty();
}

void Context::settle() noexcept {
  if (!any_unfinished_.load()) return;
  std::lock_guard lock(unfinished_mutex_);
  // Device lost or any other failure also ends the wait: nothing then runs any more.
  for (VkFence f : unfinished_) vkWaitForFences(device_, 1, &f, VK_TRUE, UINT64_MAX);
  unfinished_.clear();
  any_unfinished_.store(false);
}

void Context::settle(VkFence fence) noexcept {
  if (!any_unfinished_.load()) return;
  std::lock_guard lock(unfinished_mutex_);
  auto it = std::find(unfinished_.begin(), unfinished_.end(), fence);
  if (it == unfinished_.end()) return;
  vkWaitForFences(device_, 1, &fence, VK_TRUE, UINT64_MAX);
  unfinished_.erase(it);
  any_unfinished_.store(!unfinished_.empty());
}

void Context::record_validation_message(std::string message) {
  std::lock_guard lock(validation_mutex_);
  validation_messages_.push_back(std::move(message));
  validation_count_.fetch_add(1);
}

std::vector<std::string> Context::validation_messages() const {
  std::lock_guard lock(validation_mutex_);
  return validation_messages_;
}

void Context::check_validation(uint64_t seen, const std::string& during) const {
  if (validation_count_.load() <= seen) return;
  // Enough to act on without flooding a terminal: the first few, each cut to a sane length.
  constexpr size_t kShown = 8, kChars = 2000;
  std::lock_guard lock(validation_mutex_);
  const size_t first = static_cast<size_t>(std::min<uint64_t>(seen, validation_messages_.size()));
  const size_t count = validation_messages_.size() - first;
  std::string text = "the Vulkan validation layer reported " + std::to_string(count) +
                     " message(s) during " + during + ":";
  for (size_t i = first; i < validation_messages_.size() && i < first + kShown; ++i) {
    const std::string& m = validation_messages_[i];
    text += "\n  " + (m.size() > kChars ? m.substr(0, kChars) + "..." : m);
  }
  if (count > kShown) text += "\n  (" + std::to_string(count - kShown) + " more)";
  fail(ErrorCode::kValidation, std::move(text));
}

}  // namespace vkflow::rt
