// Turning VkResult into vkflow errors, and RAII ownership of Vulkan handles.
#pragma once

#include <vulkan/vulkan.h>

#include <string>
#include <utility>

#include "runtime/error.hpp"

namespace vkflow::rt {

// Maps a failed VkResult to the ErrorCode a caller can act on.
ErrorCode error_code_for(VkResult result);
const char* vk_result_name(VkResult result);

// Throws vkflow::Exception naming `what` when `result` is not VK_SUCCESS.
void vk_check(VkResult result, const char* what);

// Owns one Vulkan handle; `Destroy` knows how to release it (and what parent it needs).
template <class Handle, class Destroy>
class Owned {
 public:
  Owned() = default;
  Owned(Handle handle, Destroy destroy) : handle_(handle), destroy_(std::move(destroy)) {}
  Owned(const Owned&) = delete;
  Owned& operator=(const Owned&) = delete;
  Owned(Owned&& other) noexcept
      : handle_(std::exchange(other.handle_, VK_NULL_HANDLE)),
        destroy_(std::move(other.destroy_)) {}
  Owned& operator=(Owned&& other) noexcept {
    if (this != &other) {
      reset();
      handle_ = std::exchange(other.handle_, VK_NULL_HANDLE);
      destroy_ = std::move(other.destroy_);
    }
    return *this;
  }
  ~Owned() { reset(); }

  void reset() {
    if (handle_ != VK_NULL_HANDLE) destroy_(handle_);
    handle_ = VK_NULL_HANDLE;
  }
  Handle get() const { return handle_; }
  explicit operator bool() const { return handle_ != VK_NULL_HANDLE; }

 private:
  Handle handle_ = VK_NULL_HANDLE;
  Destroy destroy_{};
};

// A destroyer for handles created from a VkDevice with vkDestroyX(device, handle, nullptr).
template <class Handle, void (*DestroyFn)(VkDevice, Handle, const VkAllocationCallbacks*)>
struct DeviceChildDestroy {
  VkDevice device = VK_NULL_HANDLE;
  void operator()(Handle h) const { DestroyFn(device, h, nullptr); }
};

template <class Handle, void (*DestroyFn)(VkDevice, Handle, const VkAllocationCallbacks*)>
using DeviceOwned = Owned<Handle, DeviceChildDestroy<Handle, DestroyFn>>;

template <class Handle, void (*DestroyFn)(VkDevice, Handle, const VkAllocationCallbacks*)>
DeviceOwned<Handle, DestroyFn> own(VkDevice device, Handle handle) {
  return DeviceOwned<Handle, DestroyFn>(handle, {device});
}

using OwnedBuffer = DeviceOwned<VkBuffer, vkDestroyBuffer>;
using OwnedMemory = DeviceOwned<VkDeviceMemory, vkFreeMemory>;
using OwnedShaderModule = DeviceOwned<VkShaderModule, vkDestroyShaderModule>;
using OwnedPipeline = DeviceOwned<VkPipeline, vkDestroyPipeline>;
using OwnedPipelineLayout = DeviceOwned<VkPipelineLayout, vkDestroyPipelineLayout>;
using OwnedSetLayout = DeviceOwned<VkDescriptorSetLayout, vkDestroyDescriptorSetLayout>;
using OwnedDescriptorPool = DeviceOwned<VkDescriptorPool, vkDestroyDescriptorPool>;
using OwnedCommandPool = DeviceOwned<VkCommandPool, vkDestroyCommandPool>;
using OwnedFence = DeviceOwned<VkFence, vkDestroyFence>;
using OwnedQueryPool = DeviceOwned<VkQueryPool, vkDestroyQueryPool>;
using OwnedPipelineCache = DeviceOwned<VkPipelineCache, vkDestroyPipelineCache>;
using OwnedBufferView = DeviceOwned<VkBufferView, vkDestroyBufferView>;

}  // namespace vkflow::rt
