#include "runtime/memory.hpp"

#include <algorithm>
#include <cstdio>

#include "runtime/context.hpp"

namespace vkflow::rt {
namespace {

constexpr uint64_t kBlockBytes = 64ull << 20;

std::string mib(uint64_t bytes) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.1f MiB (%llu bytes)", static_cast<double>(bytes) / (1 << 20),
                static_cast<unsigned long long>(bytes));
  return buf;
}

uint64_t align_up(uint64_t v, uint64_t a) {
  return (v + a - 1) / a * a;
}

// The innermost open AllocationScope of this thread, if any.
thread_local AllocationCounts* current_scope = nullptr;

void count_buffer() {
  if (current_scope) current_scope->buffers_created++;
}
void count_device_allocation() {
  if (current_scope) current_scope->device_memory_allocations++;
}

}  // namespace

// llvmpipe compiles a compute shader once per combination of its bound texel buffers' static
// state, which includes whether the buffer's byte size is a power of two and, through a union
// with the view's byte range, whether bits 8-15 of that range are all zero. Tensors of sizes on
// both sides of those lines made one pipeline compile up to three times (34 compilations for
// RAFT-small's 24 pipelines), and the variant compiled first changed the next one's disk-cache
// key, so a warm cache still missed. On CPU devices every buffer is therefore padded to a size
// on the same side of both: a multiple of 16 bytes (so a view of any texel format covers it),
// not a power of two, bits 8-15 not all zero. It costs at most 287 bytes a buffer.
uint64_t variant_stable_bytes(uint64_t bytes) {
  uint64_t size = align_up(bytes, 16);
  if (((size >> 8) & 0xffu) == 0) size += 256;  // sets bit 8, carries nowhere
  if ((size & (size - 1)) == 0) size += 16;     // a power of two from 256 to 32768
  return size;
}

AllocationScope::AllocationScope(AllocationCounts& counts) : previous_(current_scope) {
  current_scope = &counts;
}
AllocationScope::~AllocationScope() {
  current_scope = previous_;
}

Buffer::Buffer(Buffer&& o) noexcept {
  *this = std::move(o);
}

Buffer& Buffer::operator=(Buffer&& o) noexcept {
  if (this == &o) return *this;
  this->~Buffer();
  buffer_ = std::move(o.buffer_);
  allocator_ = std::exchange(o.allocator_, nullptr);
  block_ = o.block_;
  offset_ = o.offset_;
  reserved_ = o.reserved_;
  size_ = o.size_;
  buffer_bytes_ = o.buffer_bytes_;
  mapped_ = std::exchange(o.mapped_, nullptr);
  name_ = std::move(o.name_);
  views_ = std::move(o.views_);
  return *this;
}

Buffer::~Buffer() {
  for (auto& view : views_) view.reset();
  buffer_.reset();
  if (allocator_) allocator_->release(block_, offset_, reserved_);
  allocator_ = nullptr;
}

VkBufferView Buffer::texel_view(VkFormat format) const {
  static constexpr std::array<std::pair<VkFormat, uint64_t>, 4> kFormats{{
      {VK_FORMAT_R32_SFLOAT, 4},
      {VK_FORMAT_R32G32B32A32_SFLOAT, 16},
      {VK_FORMAT_R16_SFLOAT, 2},
      {VK_FORMAT_R16G16B16A16_SFLOAT, 8},
  }};
  size_t slot = 0;
  while (slot < kFormats.size() && kFormats[slot].first != format) ++slot;
  if (slot == kFormats.size())
    fail(ErrorCode::kInternal,
         "texel views are R32_SFLOAT, R32G32B32A32_SFLOAT, R16_SFLOAT or "
         "R16G16B16A16_SFLOAT");
  OwnedBufferView& view = views_[slot];
  if (view) return view.get();
  if (!allocator_) fail(ErrorCode::kInternal, "texel view of an empty buffer");
  const Context& ctx = allocator_->context_;
  const uint64_t texel = kFormats[slot].second;
  const uint64_t range = buffer_bytes_ / texel * texel;
  if (range / texel > ctx.info().max_texel_buffer_elements)
    fail(ErrorCode::kTooLarge, "buffer '" + name_ + "' has " + std::to_string(range / texel) +
                                   " texels; the device's texel buffers hold at most " +
                                   std::to_string(ctx.info().max_texel_buffer_elements));
  VkBufferViewCreateInfo ci{VK_STRUCTURE_TYPE_BUFFER_VIEW_CREATE_INFO};
  ci.buffer = buffer_.get();
  ci.format = format;
  ci.offset = 0;
  ci.range = range;
  VkBufferView raw = VK_NULL_HANDLE;
  vk_check(vkCreateBufferView(ctx.device(), &ci, nullptr, &raw), "vkCreateBufferView");
  view = own<VkBufferView, vkDestroyBufferView>(ctx.device(), raw);
  return raw;
}

Allocator::Allocator(Context& context) : context_(context) {}
Allocator::~Allocator() = default;

uint32_t Allocator::choose_memory_type(uint32_t type_bits, MemoryKind kind,
                                       bool& host_visible) const {
  const auto& mem = context_.memory_properties();
  auto find = [&](VkMemoryPropertyFlags want) -> int {
    for (uint32_t i = 0; i < mem.memoryTypeCount; ++i)
      if ((type_bits & (1u << i)) && (mem.memoryTypes[i].propertyFlags & want) == want)
        return static_cast<int>(i);
    return -1;
  };
  const VkMemoryPropertyFlags host =
      VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | VK_MEMORY_PROPERTY_HOST_COHERENT_BIT;
  int type = -1;
  if (kind != MemoryKind::kStaging) {
    if (!context_.options().force_staging) type = find(VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT | host);
    if (type < 0) type = find(VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT);
    if (type < 0) type = find(0);
  } else {
    type = find(host | VK_MEMORY_PROPERTY_HOST_CACHED_BIT);
    if (type < 0) type = find(host);
  }
  if (type < 0) fail(ErrorCode::kUnsupported, "no suitable Vulkan memory type");
  const auto flags = mem.memoryTypes[type].propertyFlags;
  host_visible =
      (flags & host) == host && !(kind != MemoryKind::kStaging && context_.options().force_staging);
  return static_cast<uint32_t>(type);
}

Buffer Allocator::create(uint64_t bytes, MemoryKind kind, std::string name) {
  const auto& info = context_.info();
  if (bytes == 0) bytes = 4;
  if (kind == MemoryKind::kDevice && bytes > info.max_storage_buffer_range)
    fail(ErrorCode::kTooLarge,
         "buffer '" + name + "' needs " + mib(bytes) + " but the device binds at most " +
             mib(info.max_storage_buffer_range) + " per storage buffer (maxStorageBufferRange)");
  if (info.max_memory_allocation_size && bytes > info.max_memory_allocation_size)
    fail(ErrorCode::kTooLarge, "buffer '" + name + "' needs " + mib(bytes) +
                                   " but the device allocates at most " +
                                   mib(info.max_memory_allocation_size) + " at once");

  uint64_t buffer_bytes = bytes;
  if (info.is_cpu) {
    buffer_bytes = variant_stable_bytes(bytes);
    // A storage binding of the whole buffer must stay within the device's range.
    if (kind == MemoryKind::kDevice && buffer_bytes > info.max_storage_buffer_range)
      buffer_bytes = bytes;
  }
  VkDevice device = context_.device();
  VkBufferCreateInfo bci{VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO};
  bci.size = buffer_bytes;
  bci.usage = VK_BUFFER_USAGE_STORAGE_BUFFER_BIT | VK_BUFFER_USAGE_UNIFORM_TEXEL_BUFFER_BIT |
              VK_BUFFER_USAGE_TRANSFER_SRC_BIT | VK_BUFFER_USAGE_TRANSFER_DST_BIT;
  bci.sharingMode = VK_SHARING_MODE_EXCLUSIVE;
  VkBuffer raw = VK_NULL_HANDLE;
  vk_check(vkCreateBuffer(device, &bci, nullptr, &raw), "vkCreateBuffer");
  Buffer buffer;
  buffer.buffer_ = own<VkBuffer, vkDestroyBuffer>(device, raw);
  buffer.size_ = bytes;
  buffer.buffer_bytes_ = buffer_bytes;
  buffer.name_ = std::move(name);

  VkMemoryRequirements req;
  vkGetBufferMemoryRequirements(device, raw, &req);
  bool host_visible = false;
  const uint32_t type = choose_memory_type(req.memoryTypeBits, kind, host_visible);
  const uint64_t need = align_up(req.size, req.alignment);

  std::lock_guard lock(mutex_);
  // First fit in an existing block of the same memory type.
  for (uint32_t b = 0; b < blocks_.size(); ++b) {
    auto& block = blocks_[b];
    if (block.type_index != type || (block.mapped != nullptr) != host_visible) continue;
    for (size_t i = 0; i < block.free.size(); ++i) {
      Range& r = block.free[i];
      const uint64_t start = align_up(r.offset, req.alignment);
      if (start + need > r.offset + r.size) continue;
      const uint64_t reserved_end = start + need;
      // Split: the head (alignment gap) stays free, the tail too.
      Range head{r.offset, start - r.offset};
      Range tail{reserved_end, r.offset + r.size - reserved_end};
      block.free.erase(block.free.begin() + static_cast<std::ptrdiff_t>(i));
      if (tail.size) block.free.insert(block.free.begin() + static_cast<std::ptrdiff_t>(i), tail);
      if (head.size) block.free.insert(block.free.begin() + static_cast<std::ptrdiff_t>(i), head);
      vk_check(vkBindBufferMemory(device, raw, block.memory.get(), start), "vkBindBufferMemory");
      buffer.allocator_ = this;
      buffer.block_ = b;
      buffer.offset_ = start;
      buffer.reserved_ = need;
      buffer.mapped_ =
          host_visible && block.mapped ? static_cast<char*>(block.mapped) + start : nullptr;
      stats_.buffers_created++;
      count_buffer();
      stats_.live_bytes += need;
      stats_.peak_live_bytes = std::max(stats_.peak_live_bytes, stats_.live_bytes);
      return buffer;
    }
  }

  // A new block: large enough for this buffer, at least kBlockBytes where allowed.
  uint64_t block_size = std::max(need, kBlockBytes);
  if (info.max_memory_allocation_size)
    block_size = std::min(block_size, std::max(need, info.max_memory_allocation_size));
  const uint64_t budget = context_.options().device_memory_budget;
  if (budget && stats_.reserved_bytes + block_size > budget) {
    block_size =
        std::max(need, budget > stats_.reserved_bytes ? budget - stats_.reserved_bytes : 0);
    if (stats_.reserved_bytes + block_size > budget)
      fail(ErrorCode::kOutOfDeviceMemory,
           "buffer '" + buffer.name_ + "' needs " + mib(need) + " but only " +
               mib(budget - std::min(budget, stats_.reserved_bytes)) +
               " of the configured device memory budget remain");
  }
  VkMemoryAllocateInfo mai{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO};
  mai.allocationSize = block_size;
  mai.memoryTypeIndex = type;
  VkDeviceMemory memory = VK_NULL_HANDLE;
  const uint64_t fail_at = context_.options().fault_injection.fail_allocation_at;
  VkResult r = fail_at && ++allocation_attempts_ == fail_at
                   ? VK_ERROR_OUT_OF_DEVICE_MEMORY
                   : vkAllocateMemory(device, &mai, nullptr, &memory);
  if (r == VK_ERROR_OUT_OF_DEVICE_MEMORY || r == VK_ERROR_OUT_OF_HOST_MEMORY)
    fail(ErrorCode::kOutOfDeviceMemory,
         "the device could not allocate " + mib(block_size) + " for buffer '" + buffer.name_ +
             "' (" + vk_result_name(r) + "); " + mib(stats_.reserved_bytes) + " already allocated");
  vk_check(r, "vkAllocateMemory");
  Block block{own<VkDeviceMemory, vkFreeMemory>(device, memory), type, block_size, nullptr, {}};
  if (host_visible)
    vk_check(vkMapMemory(device, memory, 0, VK_WHOLE_SIZE, 0, &block.mapped), "vkMapMemory");
  if (block_size > need) block.free.push_back({need, block_size - need});
  stats_.device_memory_allocations++;
  count_device_allocation();
  stats_.reserved_bytes += block_size;
  vk_check(vkBindBufferMemory(device, raw, memory, 0), "vkBindBufferMemory");
  buffer.allocator_ = this;
  buffer.block_ = static_cast<uint32_t>(blocks_.size());
  buffer.offset_ = 0;
  buffer.reserved_ = need;
  buffer.mapped_ = block.mapped;
  blocks_.push_back(std::move(block));
  stats_.buffers_created++;
  count_buffer();
  stats_.live_bytes += need;
  stats_.peak_live_bytes = std::max(stats_.peak_live_bytes, stats_.live_bytes);
  return buffer;
}

void Allocator::release(uint32_t block_index, uint64_t offset, uint64_t size) {
  std::lock_guard lock(mutex_);
  auto& free = blocks_[block_index].free;
  auto it = std::lower_bound(free.begin(), free.end(), offset,
                             [](const Range& r, uint64_t o) { return r.offset < o; });
  it = free.insert(it, Range{offset, size});
  // Coalesce with the neighbours.
  if (it + 1 != free.end() && it->offset + it->size == (it + 1)->offset) {
    it->size += (it + 1)->size;
    free.erase(it + 1);
  }
  if (it != free.begin() && (it - 1)->offset + (it - 1)->size == it->offset) {
    (it - 1)->size += it->size;
    free.erase(it);
  }
  stats_.live_bytes -= size;
}

AllocatorStats Allocator::stats() const {
  std::lock_guard lock(mutex_);
  return stats_;
}

}  // namespace vkflow::rt
