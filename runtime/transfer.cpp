#include "runtime/transfer.hpp"

#include <cstring>

#include "runtime/context.hpp"
#include "runtime/sequence.hpp"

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
  Sequence seq(context);
  seq.begin();
  seq.copy(staging, dst, bytes, 0, dst_offset);
  seq.end();
  seq.submit_and_wait();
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
  Sequence seq(context);
  seq.begin();
  seq.copy(src, staging, bytes, src_offset, 0);
  seq.end();
  seq.submit_and_wait();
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

}  // namespace vkflow::rt
