// Host <-> device copies outside a recorded sequence (set-up, tests, weights upload).
// Mapped buffers are copied directly; others go through a temporary staging buffer.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "runtime/memory.hpp"

namespace vkflow::rt {

class Context;

void upload(Context& context, const Buffer& dst, const void* data, uint64_t bytes,
            uint64_t dst_offset = 0);
void download(Context& context, const Buffer& src, void* data, uint64_t bytes,
              uint64_t src_offset = 0);

// Convenience for float tensors.
Buffer upload_floats(Context& context, const std::vector<float>& values, std::string name);
std::vector<float> download_floats(Context& context, const Buffer& src, size_t count);

}  // namespace vkflow::rt
