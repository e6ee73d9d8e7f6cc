// Device buffers sub-allocated from a few large memory blocks. Freed ranges go back to the
// block's free list and are handed out again, so steady-state frames allocate nothing.
#pragma once

#include <vulkan/vulkan.h>

#include <array>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "runtime/vk_check.hpp"

namespace vkflow::rt {

class Context;
class Allocator;

// The VkBuffer size a CPU device gets for `bytes`: at least `bytes`, a multiple of 16, not a
// power of two, and with bits 8-15 not all zero, so that llvmpipe compiles each pipeline once
// whatever the sizes of the buffers it reads (the reason is in memory.cpp).
uint64_t variant_stable_bytes(uint64_t bytes);

enum class MemoryKind {
  kDevice,  // storage buffer for kernels; host-mapped only on unified-memory devices
  // The same, for a buffer that kernels bind in ranges or read as texel buffers: it may be
  // larger than the device's maxStorageBufferRange.
  kDeviceRanged,
  kStaging,  // host-visible transfer buffer
};

class Buffer {
 public:
  Buffer() = default;
  Buffer(Buffer&&) noexcept;
  Buffer& operator=(Buffer&&) noexcept;
  ~Buffer();

  VkBuffer handle() const { return buffer_.get(); }
  uint64_t size() const { return size_; }
  const std::string& name() const { return name_; }
  bool valid() const { return static_cast<bool>(buffer_); }
  // Non-null when the host can read and write this buffer directly.
  void* mapped() const { return mapped_; }
  // A view of the whole VkBuffer (which may be a little larger than size()) as a uniform texel
  // buffer of `format` (R32_SFLOAT, R32G32B32A32_SFLOAT, or their 16-bit R16_SFLOAT,
  // R16G16B16A16_SFLOAT), made on first use and kept with the buffer.
  VkBufferView texel_view(VkFormat format) const;

 private:
  friend class Allocator;
  OwnedBuffer buffer_;
  Allocator* allocator_ = nullptr;
  uint32_t block_ = 0;
  uint64_t offset_ = 0, reserved_ = 0, size_ = 0;
  uint64_t buffer_bytes_ = 0;  // the VkBuffer's size: size_, padded on CPU devices
  void* mapped_ = nullptr;
  std::string name_;
  mutable std::array<OwnedBufferView, 4> views_;  // by texel format, as texel_view orders them
};

struct AllocatorStats {
  uint64_t device_memory_allocations = 0;  // vkAllocateMemory calls so far
  uint64_t buffers_created = 0;            // Buffer objects created so far
  uint64_t reserved_bytes = 0;             // total size of all memory blocks
  uint64_t live_bytes = 0;                 // bytes held by live buffers
  uint64_t peak_live_bytes = 0;
};

// Counts the buffers and memory blocks created on one thread while a scope is open, so that
// one stream's allocations can be told apart from another's on a shared allocator.
struct AllocationCounts {
  uint64_t device_memory_allocations = 0;
  uint64_t buffers_created = 0;
};

class AllocationScope {
 public:
  explicit AllocationScope(AllocationCounts& counts);
  ~AllocationScope();
  AllocationScope(const AllocationScope&) = delete;
  AllocationScope& operator=(const AllocationScope&) = delete;

 private:
  AllocationCounts* previous_;
};

class Allocator {
 public:
  explicit Allocator(Context& context);
  ~Allocator();
  Allocator(const Allocator&) = delete;
  Allocator& operator=(const Allocator&) = delete;

  // Throws kTooLarge if `bytes` exceeds the device's storage binding or allocation limits,
  // kOutOfDeviceMemory if the device (or the configured budget) cannot hold it.
  Buffer create(uint64_t bytes, MemoryKind kind, std::string name);
  AllocatorStats stats() const;

 private:
  friend class Buffer;
  struct Range {
    uint64_t offset, size;
  };
  struct Block {
    OwnedMemory memory;
    uint32_t type_index;
    uint64_t size;
    void* mapped;
    std::vector<Range> free;  // sorted by offset, coalesced
  };
  void release(uint32_t block, uint64_t offset, uint64_t size);
  uint32_t choose_memory_type(uint32_t type_bits, MemoryKind kind, bool& host_visible) const;

  Context& context_;
  mutable std::mutex mutex_;
  std::vector<Block> blocks_;
  AllocatorStats stats_;
  uint64_t allocation_attempts_ = 0;  // vkAllocateMemory calls, for fault injection
};

}  // namespace vkflow::rt
