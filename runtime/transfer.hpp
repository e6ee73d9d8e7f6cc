// Copies outside a recorded sequence: one-shot host <-> device transfers (set-up, tests,
// weights upload) and CopyBatch, the reusable per-frame device copy.
#pragma once

#include <vulkan/vulkan.h>

#include <cstddef>
#include <cstdint>
#include <vector>

#include "runtime/memory.hpp"
#include "runtime/sequence.hpp"

namespace vkflow::rt {

class Context;

// Mapped buffers are copied directly; others go through a temporary staging buffer.
void upload(Context& context, const Buffer& dst, const void* data, uint64_t bytes,
            uint64_t dst_offset = 0);
void download(Context& context, const Buffer& src, void* data, uint64_t bytes,
              uint64_t src_offset = 0);

// Convenience for float tensors.
Buffer upload_floats(Context& context, const std::vector<float>& values, std::string name);
std::vector<float> download_floats(Context& context, const Buffer& src, size_t count);

// A list of buffer copies submitted at once, between buffers that need not be vkflow's (a
// caller's device images or output buffer). begin(), copies, submit_and_wait(): the copies
// see everything submitted to the queue before them, and everything submitted after them
// (kernels, copies) and the host see their writes. It reuses one command buffer and one
// region list, so once the list has grown to the largest batch it allocates nothing.
class CopyBatch {
 public:
  explicit CopyBatch(Context& context);

  void begin();
  void copy(VkBuffer src, VkBuffer dst, VkDeviceSize bytes, VkDeviceSize src_offset = 0,
            VkDeviceSize dst_offset = 0);
  // `rows` rows of `row_bytes`, `src_stride` and `dst_stride` bytes apart: one region when
  // both sides are packed, one per row otherwise.
  void copy_rows(VkBuffer src, VkDeviceSize src_offset, VkDeviceSize src_stride, VkBuffer dst,
                 VkDeviceSize dst_offset, VkDeviceSize dst_stride, VkDeviceSize row_bytes,
                 uint32_t rows);
  void submit_and_wait();

 private:
  CommandBuffer commands_;
  std::vector<VkBufferCopy> regions_;
  bool recording_ = false;
};

}  // namespace vkflow::rt
