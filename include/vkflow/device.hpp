// A Vulkan device the host application owns, shared with vkflow. One definition for every
// layer: the public API takes it, the runtime builds its context on it.
#pragma once

#include <vulkan/vulkan.h>

#include <cstdint>
#include <functional>

namespace vkflow {

// vkflow uses `queue` from `queue_family` and never destroys any of these handles; they must
// outlive the engine (and every session of it).
struct ExternalDevice {
  VkInstance instance = VK_NULL_HANDLE;
  VkPhysicalDevice physical_device = VK_NULL_HANDLE;
  VkDevice device = VK_NULL_HANDLE;
  uint32_t queue_family = 0;
  VkQueue queue = VK_NULL_HANDLE;
  // Whether `device` was created with storageBuffer16BitAccess enabled (Precision::kFp16
  // needs it).
  bool storage_16bit_enabled = false;
  // Called around every vkQueueSubmit vkflow makes, so the caller can serialise access to a
  // queue it also submits to. Without them, vkflow serialises its own submits only, and the
  // caller must not submit to `queue` while a vkflow call is running.
  std::function<void()> lock_queue;
  std::function<void()> unlock_queue;
};

}  // namespace vkflow
