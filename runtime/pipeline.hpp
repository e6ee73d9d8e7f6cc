// Compute pipelines built once from embedded SPIR-V and cached by (shader, specialisation).
#pragma once

#include <vulkan/vulkan.h>

#include <array>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <span>
#include <string>
#include <vector>

#include "runtime/vk_check.hpp"

namespace vkflow::rt {

class Context;

// A shader and how it is specialised. Constant ids 0, 1, 2 are the workgroup size
// (local_size_{x,y,z}_id); ids from 3 on are the kernel's own (tile shapes, variants).
struct PipelineDesc {
  std::string shader;                // cache key and error messages
  std::span<const uint32_t> spirv;   // embedded words
  uint32_t bindings = 0;             // buffers at bindings 0..n-1 (storage buffers unless
                                     // marked in texel_bindings)
  uint32_t push_constant_bytes = 0;  // ≤ 128
  std::array<uint32_t, 3> workgroup{64, 1, 1};
  std::vector<uint32_t> constants;  // values for constant ids 3, 4, ...
  uint32_t texel_bindings = 0;      // bit mask of bindings that are uniform texel buffers
};

class Pipeline {
 public:
  VkPipeline handle() const { return pipeline_.get(); }
  VkPipelineLayout layout() const { return layout_.get(); }
  VkDescriptorSetLayout set_layout() const { return set_layout_.get(); }
  const PipelineDesc& desc() const { return desc_; }
  // Records how many times a recorded sequence used this pipeline (diagnostics only).
  const std::string& key() const { return key_; }

 private:
  friend class PipelineCache;
  PipelineDesc desc_;
  std::string key_;
  OwnedShaderModule module_;
  OwnedSetLayout set_layout_;
  OwnedPipelineLayout layout_;
  OwnedPipeline pipeline_;
};

class PipelineCache {
 public:
  explicit PipelineCache(Context& context);
  ~PipelineCache();
  // Thread-safe; the returned pipeline lives as long as the cache (the Context).
  const Pipeline& get(const PipelineDesc& desc);
  size_t size() const;

 private:
  Context& context_;
  mutable std::mutex mutex_;
  OwnedPipelineCache cache_;
  std::map<std::string, std::unique_ptr<Pipeline>> pipelines_;
};

}  // namespace vkflow::rt
