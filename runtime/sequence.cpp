#include "runtime/sequence.hpp"

#include <algorithm>

#include "runtime/context.hpp"

namespace vkflow::rt {
namespace {

constexpr uint32_t kSetsPerPool = 256;
constexpr uint32_t kMaxQueries = 512;
constexpr uint32_t kMaxProfiledQueries = 16384;  // a timestamp pair per dispatch
constexpr uint32_t kUntimed = UINT32_MAX;        // an open scope that got no queries

bool contains(const std::vector<VkBuffer>& v, VkBuffer b) {
  return std::find(v.begin(), v.end(), b) != v.end();
}

}  // namespace

CommandBuffer::CommandBuffer(Context& context) : context_(context) {
  VkDevice device = context_.device();
  VkCommandPoolCreateInfo pci{VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO};
  pci.flags = VK_COMMAND_POOL_CREATE_RESET_COMMAND_BUFFER_BIT;
  pci.queueFamilyIndex = context_.queue_family();
  VkCommandPool pool = VK_NULL_HANDLE;
  vk_check(vkCreateCommandPool(device, &pci, nullptr, &pool), "vkCreateCommandPool");
  pool_ = own<VkCommandPool, vkDestroyCommandPool>(device, pool);

  VkCommandBufferAllocateInfo ai{VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO};
  ai.commandPool = pool;
  ai.level = VK_COMMAND_BUFFER_LEVEL_PRIMARY;
  ai.commandBufferCount = 1;
  vk_check(vkAllocateCommandBuffers(device, &ai, &cmd_), "vkAllocateCommandBuffers");

  VkFenceCreateInfo fci{VK_STRUCTURE_TYPE_FENCE_CREATE_INFO};
  VkFence fence = VK_NULL_HANDLE;
  vk_check(vkCreateFence(device, &fci, nullptr, &fence), "vkCreateFence");
  fence_ = own<VkFence, vkDestroyFence>(device, fence);
}

CommandBuffer::~CommandBuffer() {
  if (fence_) context_.settle(fence_.get());
}

void CommandBuffer::begin(VkCommandBufferUsageFlags flags) {
  // Resetting a buffer the device still executes is undefined: wait for a timed-out run.
  context_.settle(fence_.get());
  vk_check(vkResetCommandBuffer(cmd_, 0), "vkResetCommandBuffer");
  VkCommandBufferBeginInfo bi{VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO};
  bi.flags = flags;
  vk_check(vkBeginCommandBuffer(cmd_, &bi), "vkBeginCommandBuffer");
}

void CommandBuffer::end() {
  vk_check(vkEndCommandBuffer(cmd_), "vkEndCommandBuffer");
}

void CommandBuffer::submit_and_wait() {
  context_.submit_and_wait(cmd_, fence_.get());
}

Sequence::Sequence(Context& context)
    : context_(context), commands_(context), cmd_(commands_.handle()) {
  create_queries(kMaxQueries);
}

void Sequence::create_queries(uint32_t count) {
  if (!context_.info().timestamps_supported) return;
  VkDevice device = context_.device();
  VkQueryPoolCreateInfo qci{VK_STRUCTURE_TYPE_QUERY_POOL_CREATE_INFO};
  qci.queryType = VK_QUERY_TYPE_TIMESTAMP;
  qci.queryCount = count;
  VkQueryPool qp = VK_NULL_HANDLE;
  vk_check(vkCreateQueryPool(device, &qci, nullptr, &qp), "vkCreateQueryPool");
  queries_ = own<VkQueryPool, vkDestroyQueryPool>(device, qp);
  query_capacity_ = count;
}

// The descriptor and query pools go before commands_: a timed-out run must end first.
Sequence::~Sequence() {
  context_.settle(commands_.fence());
}

void Sequence::begin(bool profile_dispatches) {
  context_.settle(commands_.fence());  // the pools below may still be in use after a timeout
  if (profile_dispatches != profile_dispatches_) {
    profile_dispatches_ = profile_dispatches;
    create_queries(profile_dispatches ? kMaxProfiledQueries : kMaxQueries);
  }
  for (auto& p : descriptor_pools_)
    vk_check(vkResetDescriptorPool(context_.device(), p.get(), 0), "vkResetDescriptorPool");
  // Keep one pool for reuse; the rest are released.
  if (descriptor_pools_.size() > 1) descriptor_pools_.resize(1);
  sets_in_current_pool_ = 0;
  retired_scratch_.clear();
  commands_.begin();
  if (queries_) vkCmdResetQueryPool(cmd_, queries_.get(), 0, query_capacity_);
  query_count_ = 0;
  labels_.clear();
  open_labels_.clear();
  written_.clear();
  read_.clear();
  src_stages_ = 0;
  dispatches_ = 0;
  recording_ = true;
  recorded_ = false;
}

VkDescriptorSet Sequence::allocate_set(VkDescriptorSetLayout layout, uint32_t bindings) {
  VkDevice device = context_.device();
  if (descriptor_pools_.empty() || sets_in_current_pool_ >= kSetsPerPool) {
    if (!descriptor_pools_.empty() && sets_in_current_pool_ >= kSetsPerPool) {
      sets_in_current_pool_ = 0;
    }
    VkDescriptorPoolSize sizes[2] = {{VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, kSetsPerPool * 8},
                                     {VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER, kSetsPerPool * 8}};
    VkDescriptorPoolCreateInfo dpci{VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO};
    dpci.maxSets = kSetsPerPool;
    dpci.poolSizeCount = 2;
    dpci.pPoolSizes = sizes;
    VkDescriptorPool pool = VK_NULL_HANDLE;
    vk_check(vkCreateDescriptorPool(device, &dpci, nullptr, &pool), "vkCreateDescriptorPool");
    descriptor_pools_.push_back(own<VkDescriptorPool, vkDestroyDescriptorPool>(device, pool));
  }
  if (bindings > 8) fail(ErrorCode::kInternal, "a kernel binds more than 8 buffers");
  VkDescriptorSetAllocateInfo ai{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_ALLOCATE_INFO};
  ai.descriptorPool = descriptor_pools_.back().get();
  ai.descriptorSetCount = 1;
  ai.pSetLayouts = &layout;
  VkDescriptorSet set = VK_NULL_HANDLE;
  vk_check(vkAllocateDescriptorSets(device, &ai, &set), "vkAllocateDescriptorSets");
  ++sets_in_current_pool_;
  return set;
}

void Sequence::flush_barriers(VkPipelineStageFlags dst_stage) {
  if (written_.empty() && read_.empty()) return;
  // The tracking forgets every access at a barrier, so the barrier must order them before
  // every later command, of either kind: a copy's read followed by a dispatch, then a copy
  // writing the same buffer, would otherwise race (write-after-read across stages).
  dst_stage |= VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT | VK_PIPELINE_STAGE_TRANSFER_BIT;
  // Access masks must match the stages they are paired with.
  VkAccessFlags src_access = 0, dst_access = 0;
  if (src_stages_ & VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT) src_access |= VK_ACCESS_SHADER_WRITE_BIT;
  if (src_stages_ & VK_PIPELINE_STAGE_TRANSFER_BIT) src_access |= VK_ACCESS_TRANSFER_WRITE_BIT;
  if (dst_stage & VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT)
    dst_access |= VK_ACCESS_SHADER_READ_BIT | VK_ACCESS_SHADER_WRITE_BIT;
  if (dst_stage & VK_PIPELINE_STAGE_TRANSFER_BIT)
    dst_access |= VK_ACCESS_TRANSFER_READ_BIT | VK_ACCESS_TRANSFER_WRITE_BIT;
  std::vector<VkBufferMemoryBarrier> barriers;
  for (VkBuffer b : written_) {
    VkBufferMemoryBarrier bb{VK_STRUCTURE_TYPE_BUFFER_MEMORY_BARRIER};
    bb.srcAccessMask = src_access;
    bb.dstAccessMask = dst_access;
    bb.srcQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED;
    bb.dstQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED;
    bb.buffer = b;
    bb.offset = 0;
    bb.size = VK_WHOLE_SIZE;
    barriers.push_back(bb);
  }
  // Write-after-read needs only an execution dependency, which the stage masks give.
  const VkPipelineStageFlags src =
      src_stages_ ? src_stages_ : VkPipelineStageFlags{VK_PIPELINE_STAGE_TOP_OF_PIPE_BIT};
  vkCmdPipelineBarrier(cmd_, src, dst_stage, 0, 0, nullptr, static_cast<uint32_t>(barriers.size()),
                       barriers.data(), 0, nullptr);
  written_.clear();
  read_.clear();
  src_stages_ = 0;
}

void Sequence::hazard(const Buffer& buffer, Access access, VkPipelineStageFlags stage) {
  VkBuffer b = buffer.handle();
  const bool writes = access != Access::kRead;
  // Read-after-write, write-after-write, write-after-read.
  if (contains(written_, b) || (writes && contains(read_, b))) flush_barriers(stage);
}

void Sequence::dispatch(const Pipeline& pipeline, std::span<const BufferArg> args,
                        std::span<const std::byte> push, std::array<uint32_t, 3> groups) {
  if (!recording_) fail(ErrorCode::kInternal, "Sequence::dispatch outside begin/end");
  const auto& desc = pipeline.desc();
  if (args.size() != desc.bindings)
    fail(ErrorCode::kInternal, desc.shader + ": " + std::to_string(args.size()) +
                                   " buffers given for " + std::to_string(desc.bindings) +
                                   " bindings");
  if (push.size() != desc.push_constant_bytes)
    fail(ErrorCode::kInternal, desc.shader + ": push constants of " + std::to_string(push.size()) +
                                   " bytes, pipeline expects " +
                                   std::to_string(desc.push_constant_bytes));
  const auto& maxg = context_.info().max_workgroup_count;
  for (int i = 0; i < 3; ++i)
    if (groups[i] > maxg[i])
      fail(ErrorCode::kTooLarge, desc.shader + ": " + std::to_string(groups[i]) +
                                     " workgroups along axis " + std::to_string(i) +
                                     " exceed the device's " + std::to_string(maxg[i]));
  if (groups[0] == 0 || groups[1] == 0 || groups[2] == 0) return;

  for (const auto& a : args) hazard(*a.buffer, a.access, VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT);

  VkDescriptorSet set = allocate_set(pipeline.set_layout(), desc.bindings);
  std::vector<VkDescriptorBufferInfo> infos(args.size());
  std::vector<VkBufferView> views(args.size());
  std::vector<VkWriteDescriptorSet> writes(args.size());
  for (size_t i = 0; i < args.size(); ++i) {
    const bool texel = (desc.texel_bindings >> i) & 1u;
    if (texel != (args[i].texel_format != VK_FORMAT_UNDEFINED))
      fail(ErrorCode::kInternal, desc.shader + ": binding " + std::to_string(i) +
                                     (texel ? " is a texel buffer" : " is a storage buffer"));
    writes[i] = {VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET};
    writes[i].dstSet = set;
    writes[i].dstBinding = static_cast<uint32_t>(i);
    writes[i].descriptorCount = 1;
    if (texel) {
      if (args[i].offset != 0 || args[i].range != VK_WHOLE_SIZE)
        fail(ErrorCode::kInternal,
             desc.shader + ": binding " + std::to_string(i) + " is a texel buffer, bound whole");
      views[i] = args[i].buffer->texel_view(args[i].texel_format);
      writes[i].descriptorType = VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER;
      writes[i].pTexelBufferView = &views[i];
    } else {
      infos[i] = {args[i].buffer->handle(), args[i].offset, args[i].range};
      writes[i].descriptorType = VK_DESCRIPTOR_TYPE_STORAGE_BUFFER;
      writes[i].pBufferInfo = &infos[i];
    }
  }
  vkUpdateDescriptorSets(context_.device(), static_cast<uint32_t>(writes.size()), writes.data(), 0,
                         nullptr);
  vkCmdBindPipeline(cmd_, VK_PIPELINE_BIND_POINT_COMPUTE, pipeline.handle());
  vkCmdBindDescriptorSets(cmd_, VK_PIPELINE_BIND_POINT_COMPUTE, pipeline.layout(), 0, 1, &set, 0,
                          nullptr);
  if (!push.empty())
    vkCmdPushConstants(cmd_, pipeline.layout(), VK_SHADER_STAGE_COMPUTE_BIT, 0,
                       static_cast<uint32_t>(push.size()), push.data());
  if (profile_dispatches_) begin_label("dispatch " + desc.shader);
  vkCmdDispatch(cmd_, groups[0], groups[1], groups[2]);
  if (profile_dispatches_) end_label();
  ++dispatches_;

  for (const auto& a : args) {
    VkBuffer b = a.buffer->handle();
    if (a.access != Access::kRead && !contains(written_, b)) written_.push_back(b);
    if (a.access != Access::kWrite && !contains(read_, b)) read_.push_back(b);
  }
  src_stages_ |= VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT;
}

void Sequence::copy(const Buffer& src, const Buffer& dst, uint64_t bytes, uint64_t src_offset,
                    uint64_t dst_offset) {
  if (!recording_) fail(ErrorCode::kInternal, "Sequence::copy outside begin/end");
  if (src_offset + bytes > src.size() || dst_offset + bytes > dst.size())
    fail(ErrorCode::kInternal, "copy of " + std::to_string(bytes) + " bytes from '" + src.name() +
                                   "' to '" + dst.name() + "' is out of range");
  hazard(src, Access::kRead, VK_PIPELINE_STAGE_TRANSFER_BIT);
  hazard(dst, Access::kWrite, VK_PIPELINE_STAGE_TRANSFER_BIT);
  VkBufferCopy region{src_offset, dst_offset, bytes};
  vkCmdCopyBuffer(cmd_, src.handle(), dst.handle(), 1, &region);
  if (!contains(written_, dst.handle())) written_.push_back(dst.handle());
  if (!contains(read_, src.handle())) read_.push_back(src.handle());
  src_stages_ |= VK_PIPELINE_STAGE_TRANSFER_BIT;
}

const Buffer& Sequence::scratch(uint32_t slot, uint64_t bytes) {
  if (slot >= scratch_.size()) scratch_.resize(slot + 1);
  Buffer& b = scratch_[slot];
  if (!b.valid() || b.size() < bytes) {
    if (b.valid()) retired_scratch_.push_back(std::move(b));
    b = context_.allocator().create(bytes, MemoryKind::kDevice, "scratch " + std::to_string(slot));
  }
  return b;
}

void Sequence::begin_label(std::string label) {
  // Past the query pool's capacity a scope is not timed, but still opened, so that its
  // end_label closes it and not the scope around it.
  if (!queries_ || query_count_ + 2 > query_capacity_) {
    open_labels_.push_back(kUntimed);
    return;
  }
  open_labels_.push_back(static_cast<uint32_t>(labels_.size()));
  labels_.push_back({std::move(label), query_count_, 0.0});
  vkCmdWriteTimestamp(cmd_, VK_PIPELINE_STAGE_TOP_OF_PIPE_BIT, queries_.get(), query_count_++);
  // The end query is written by end_label; reserve its slot now so nesting works.
  ++query_count_;
}

void Sequence::end_label() {
  if (open_labels_.empty()) return;
  const uint32_t open = open_labels_.back();
  open_labels_.pop_back();
  if (open == kUntimed) return;
  const uint32_t first = labels_[open].first_query;
  vkCmdWriteTimestamp(cmd_, VK_PIPELINE_STAGE_BOTTOM_OF_PIPE_BIT, queries_.get(), first + 1);
}

void Sequence::begin_op(const std::string& name, double flops) {
  if (!profile_dispatches_) return;
  const size_t before = labels_.size();
  begin_label("op " + name);
  if (labels_.size() > before) labels_.back().flops = flops;
}

void Sequence::end_op() {
  if (profile_dispatches_ && recording_) end_label();
}

void Sequence::end() {
  if (!recording_) fail(ErrorCode::kInternal, "Sequence::end without begin");
  while (!open_labels_.empty()) end_label();
  // Make the last writes visible to the host (downloads read mapped memory).
  VkMemoryBarrier mb{VK_STRUCTURE_TYPE_MEMORY_BARRIER};
  mb.srcAccessMask = VK_ACCESS_SHADER_WRITE_BIT | VK_ACCESS_TRANSFER_WRITE_BIT;
  mb.dstAccessMask = VK_ACCESS_HOST_READ_BIT;
  vkCmdPipelineBarrier(cmd_, VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT | VK_PIPELINE_STAGE_TRANSFER_BIT,
                       VK_PIPELINE_STAGE_HOST_BIT, 0, 1, &mb, 0, nullptr, 0, nullptr);
  commands_.end();
  recording_ = false;
  recorded_ = true;
}

void Sequence::submit_and_wait() {
  if (!recorded_) fail(ErrorCode::kInternal, "Sequence::submit_and_wait before end()");
  commands_.submit_and_wait();
  last_results_.assign(query_count_, 0);
  if (queries_ && query_count_ > 0)
    vk_check(
        vkGetQueryPoolResults(context_.device(), queries_.get(), 0, query_count_,
                              last_results_.size() * sizeof(uint64_t), last_results_.data(),
                              sizeof(uint64_t), VK_QUERY_RESULT_64_BIT | VK_QUERY_RESULT_WAIT_BIT),
        "vkGetQueryPoolResults");
}

std::vector<StageTiming> Sequence::timings() const {
  std::vector<StageTiming> out;
  const double ns = context_.info().timestamp_period_ns;
  for (const Label& l : labels_) {
    if (l.first_query + 1 >= last_results_.size()) continue;
    const uint64_t t0 = last_results_[l.first_query], t1 = last_results_[l.first_query + 1];
    out.push_back({l.name, t1 >= t0 ? static_cast<double>(t1 - t0) * ns * 1e-6 : 0.0, l.flops});
  }
  return out;
}

}  // namespace vkflow::rt
