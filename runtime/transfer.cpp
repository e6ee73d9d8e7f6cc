#include "runtime/transfer.hpp"

#include <cstring>

#include "runtime/context.hpp"

namespace vkflow::rt {

void upload(Context& context, const Buffer& dst, const void* data, uint64_t bytes,
            uint64_t dst_offset) {
  if (dst_offset + bytes > dst.size())
    fail(ErrorCode::kInternal, "upload past the end of '" + dst.name() + "'");
  if (dst.mapped()) {
    std::memcpy(static_cast<char*>(dst.mapped()) + dst_offset, data, bytes);
    return;
  }
  Buffer staging = context.allocator().create(bytes, MemoryKind::kStaging, dst.name() + ".staging");
  std::memcpy(staging.mapped(), data, bytes);
  CopyBatch batch(context);
  batch.begin();
  batch.copy(staging.handle(), dst.handle(), bytes, 0, dst_offset);
  batch.submit_and_wait();
}

void download(Context& context, const Buffer& src, void* data, uint64_t bytes,
              uint64_t src_offset) {
  if (src_offset + bytes > src.size())
    fail(ErrorCode::kInternal, "download past the end of '" + src.name() + "'");
  if (src.mapped()) {
    std::memcpy(data, static_cast<const char*>(src.mapped()) + src_offset, bytes);
    return;
  }
  Buffer staging = context.allocator().create(bytes, MemoryKind::kStaging, src.name() + ".staging");
  CopyBatch batch(context);
  batch.begin();
  batch.copy(src.handle(), staging.handle(), bytes, src_offset, 0);
  batch.submit_and_wait();
  std::memcpy(data, staging.mapped(), bytes);
}

Buffer upload_floats(Context& context, const std::vector<float>& values, std::string name) {
  Buffer b = context.allocator().create(values.size() * sizeof(float), MemoryKind::kDevice,
                                        std::move(name));
  upload(context, b, values.data(), values.size() * sizeof(float));
  return b;
}

std::vector<float> download_floats(Context& context, const Buffer& src, size_t count) {
  std::vector<float> v(count);
  download(context, src, v.data(), count * sizeof(float));
  return v;
}

CopyBatch::CopyBatch(Context& context) : commands_(context) {}

void CopyBatch::begin() {
  commands_.begin(VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT);
  recording_ = true;
  // Earlier submissions' kernels and copies wrote what these copies read (or read what they
  // overwrite); queue order alone does not make those writes visible.
  VkMemoryBarrier mb{VK_STRUCTURE_TYPE_MEMORY_BARRIER};
  mb.srcAccessMask = VK_ACCESS_SHADER_WRITE_BIT | VK_ACCESS_TRANSFER_WRITE_BIT;
  mb.dstAccessMask = VK_ACCESS_TRANSFER_READ_BIT | VK_ACCESS_TRANSFER_WRITE_BIT;
  vkCmdPipelineBarrier(commands_.handle(),
                       VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT | VK_PIPELINE_STAGE_TRANSFER_BIT,
                       VK_PIPELINE_STAGE_TRANSFER_BIT, 0, 1, &mb, 0, nullptr, 0, nullptr);
}

void CopyBatch::copy(VkBuffer src, VkBuffer dst, VkDeviceSize bytes, VkDeviceSize src_offset,
                     VkDeviceSize dst_offset) {
  if (!recording_) fail(ErrorCode::kInternal, "CopyBatch::copy outside begin/submit");
  const VkBufferCopy region{src_offset, dst_offset, bytes};
  vkCmdCopyBuffer(commands_.handle(), src, dst, 1, &region);
}

void CopyBatch::copy_rows(VkBuffer src, VkDeviceSize src_offset, VkDeviceSize src_stride,
                          VkBuffer dst, VkDeviceSize dst_offset, VkDeviceSize dst_stride,
                          VkDeviceSize row_bytes, uint32_t rows) {
  if (!recording_) fail(ErrorCode::kInternal, "CopyBatch::copy_rows outside begin/submit");
  if (rows == 0) return;
  if (src_stride == row_bytes && dst_stride == row_bytes) {
    copy(src, dst, row_bytes * rows, src_offset, dst_offset);
    return;
  }
  regions_.resize(rows);  // keeps its capacity: allocates only when a batch outgrows it
  for (uint32_t y = 0; y < rows; ++y)
    regions_[y] = {src_offset + y * src_stride, dst_offset + y * dst_stride, row_bytes};
  vkCmdCopyBuffer(commands_.handle(), src, dst, rows, regions_.data());
}

void CopyBatch::submit_and_wait() {
  if (!recording_) fail(ErrorCode::kInternal, "CopyBatch::submit_and_wait without begin");
  recording_ = false;
  // Later submissions read the copied bytes in kernels or copies; the host reads staging.
  VkMemoryBarrier mb{VK_STRUCTURE_TYPE_MEMORY_BARRIER};
  mb.srcAccessMask = VK_ACCESS_TRANSFER_WRITE_BIT;
  mb.dstAccessMask =
      VK_ACCESS_SHADER_READ_BIT | VK_ACCESS_TRANSFER_READ_BIT | VK_ACCESS_HOST_READ_BIT;
  vkCmdPipelineBarrier(commands_.handle(), VK_PIPELINE_STAGE_TRANSFER_BIT,
                       VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT | VK_PIPELINE_STAGE_TRANSFER_BIT |
                           VK_PIPELINE_STAGE_HOST_BIT,
                       0, 1, &mb, 0, nullptr, 0, nullptr);
  commands_.end();
  commands_.submit_and_wait();
}

}  // namespace vkflow::rt
