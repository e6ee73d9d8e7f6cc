// A recorded list of dispatches and copies: record once, submit as often as needed.
// The sequence tracks which buffers each dispatch reads and writes and inserts the buffer
// barriers a dependent dispatch needs; nothing else is synchronised.
#pragma once

#include <vulkan/vulkan.h>

#include <cstdint>
#include <deque>
#include <initializer_list>
#include <memory>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "runtime/memory.hpp"
#include "runtime/pipeline.hpp"

namespace vkflow::rt {

class Context;

enum class Access { kRead, kWrite, kReadWrite };

struct BufferArg {
  const Buffer* buffer;
  Access access;
  VkFormat texel_format = VK_FORMAT_UNDEFINED;  // set: bound as a uniform texel buffer
  // Storage buffers only: the bound byte range (a buffer larger than the device's
  // maxStorageBufferRange is bound a range at a time; the offset a multiple of
  // minStorageBufferOffsetAlignment).
  uint64_t offset = 0, range = VK_WHOLE_SIZE;
};

inline BufferArg in(const Buffer& b) {
  return {&b, Access::kRead};
}
inline BufferArg out(const Buffer& b) {
  return {&b, Access::kWrite};
}
inline BufferArg inout(const Buffer& b) {
  return {&b, Access::kReadWrite};
}
inline BufferArg out_range(const Buffer& b, uint64_t offset, uint64_t bytes) {
  return {&b, Access::kWrite, VK_FORMAT_UNDEFINED, offset, bytes};
}
// Read through the texture path: one float, or one vec4, per texel, stored as 32-bit floats
// or (`half`) 16-bit ones; the shader reads fp32 either way.
inline BufferArg texels(const Buffer& b, bool half = false) {
  return {&b, Access::kRead, half ? VK_FORMAT_R16_SFLOAT : VK_FORMAT_R32_SFLOAT};
}
inline BufferArg texels4(const Buffer& b, bool half = false) {
  return {&b, Access::kRead, half ? VK_FORMAT_R16G16B16A16_SFLOAT : VK_FORMAT_R32G32B32A32_SFLOAT};
}

// One primary command buffer with its own pool and fence, re-recorded for every use: the
// submission slot under a Sequence and a CopyBatch.
class CommandBuffer {
 public:
  explicit CommandBuffer(Context& context);
  // Waits for a submission of this buffer that timed out: the device may still read it.
  ~CommandBuffer();
  CommandBuffer(const CommandBuffer&) = delete;
  CommandBuffer& operator=(const CommandBuffer&) = delete;

  VkCommandBuffer handle() const { return cmd_; }
  VkFence fence() const { return fence_.get(); }
  // Resets and begins a new recording.
  void begin(VkCommandBufferUsageFlags flags = 0);
  void end();
  // Submits the recording and waits for it (serialised with the context's other submits).
  void submit_and_wait();

 private:
  Context& context_;
  OwnedCommandPool pool_;
  VkCommandBuffer cmd_ = VK_NULL_HANDLE;
  OwnedFence fence_;
};

struct StageTiming {
  std::string label;
  double milliseconds;
  double flops = 0;  // the arithmetic an op scope declared (begin_op), else 0
};

class Sequence {
 public:
  explicit Sequence(Context& context);
  ~Sequence();
  Sequence(const Sequence&) = delete;
  Sequence& operator=(const Sequence&) = delete;

  // Starts a new recording (discarding any previous one). `profile_dispatches` (diagnostics):
  // every dispatch is a timestamp scope of its own, labelled "dispatch <shader>", nested in
  // the open labels.
  void begin(bool profile_dispatches = false);
  // Binds `args` to bindings 0..n-1, pushes `push` bytes, dispatches `groups`.
  void dispatch(const Pipeline& pipeline, std::span<const BufferArg> args,
                std::span<const std::byte> push, std::array<uint32_t, 3> groups);
  void dispatch(const Pipeline& pipeline, std::initializer_list<BufferArg> args,
                std::span<const std::byte> push, std::array<uint32_t, 3> groups) {
    dispatch(pipeline, std::span<const BufferArg>(args.begin(), args.size()), push, groups);
  }
  void copy(const Buffer& src, const Buffer& dst, uint64_t bytes, uint64_t src_offset = 0,
            uint64_t dst_offset = 0);
  // A device buffer of at least `bytes` for temporaries passed between the dispatches of this
  // recording; `slot` tells temporaries that are alive together apart. A larger request for a
  // slot makes a new buffer; the old one stays until the next begin(), because commands
  // already recorded use it.
  const Buffer& scratch(uint32_t slot, uint64_t bytes);
  // Timestamp scopes: everything recorded between begin_label and end_label.
  void begin_label(std::string label);
  void end_label();
  // In a profiled recording only (diagnostics), the dispatches until end_op as one timestamp
  // scope "op <name>" that carries the floating-point operations they do, so that a benchmark
  // can give GFLOP/s per kind of op; otherwise neither records anything.
  void begin_op(const std::string& name, double flops);
  void end_op();
  void end();

  // Submits the recording and waits; afterwards timings() holds this run's stage times.
  void submit_and_wait();
  std::vector<StageTiming> timings() const;
  size_t dispatch_count() const { return dispatches_; }

  template <class T>
  static std::span<const std::byte> bytes_of(const T& value) {
    return std::as_bytes(std::span<const T, 1>(&value, 1));
  }

 private:
  void create_queries(uint32_t count);
  void hazard(const Buffer& buffer, Access access, VkPipelineStageFlags stage);
  void flush_barriers(VkPipelineStageFlags dst_stage);
  VkDescriptorSet allocate_set(VkDescriptorSetLayout layout, uint32_t bindings);

  Context& context_;
  CommandBuffer commands_;
  VkCommandBuffer cmd_ = VK_NULL_HANDLE;  // commands_.handle()
  std::vector<OwnedDescriptorPool> descriptor_pools_;
  uint32_t sets_in_current_pool_ = 0;
  OwnedQueryPool queries_;
  uint32_t query_capacity_ = 0;
  uint32_t query_count_ = 0;
  struct Label {
    std::string name;
    uint32_t first_query;
    double flops;
  };
  std::vector<Label> labels_;
  std::vector<uint32_t> open_labels_;
  std::vector<uint64_t> last_results_;
  bool recording_ = false, recorded_ = false, profile_dispatches_ = false;
  size_t dispatches_ = 0;

  std::deque<Buffer> scratch_;  // a deque: growing it keeps references to its buffers valid
  std::vector<Buffer> retired_scratch_;

  // Hazard tracking since the last barrier.
  std::vector<VkBuffer> written_, read_;
  VkPipelineStageFlags src_stages_ = 0;
};

}  // namespace vkflow::rt
