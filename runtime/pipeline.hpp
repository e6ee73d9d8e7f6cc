// Compute pipelines built once from embedded SPIR-V and cached by (shader, specialisation),
// with the driver's VkPipelineCache data kept in a file between processes.
#pragma once

#include <vulkan/vulkan.h>

#include <array>
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <span>
#include <string>
#include <vector>

#include "runtime/error.hpp"
#include "runtime/vk_check.hpp"

namespace vkflow::rt {

class Context;
struct DeviceInfo;

// The folder for vkflow's pipeline cache files: $VKFLOW_PIPELINE_CACHE_DIR, else
// $XDG_CACHE_HOME/vkflow, else $HOME/.cache/vkflow; empty when none is set. Whatever the
// folder, VKFLOW_PIPELINE_CACHE=0 keeps nothing.
std::filesystem::path default_pipeline_cache_dir();
// The file in `dir` for this device's pipelines, named by vendor, device and
// pipelineCacheUUID so that another GPU or driver build never reads it.
std::filesystem::path pipeline_cache_file(const std::filesystem::path& dir,
                                          const DeviceInfo& device);
// Why `data` is not pipeline cache data this device accepts (a VkPipelineCacheHeaderVersionOne
// naming its vendor, device and pipelineCacheUUID), or "" when it is. Checked before the
// driver sees a file, so a truncated or foreign file is dropped rather than trusted.
std::string pipeline_cache_mismatch(std::span<const uint8_t> data, const DeviceInfo& device);
// A cache file larger than this is not read (no driver writes one near it).
inline constexpr uint64_t kMaxPipelineCacheFileBytes = 256ull << 20;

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
  // Starts from the context's pipeline cache file when it holds data for this device.
  explicit PipelineCache(Context& context);
  // Saves (as save() does) and ignores a failure: a cache that cannot be written only costs
  // compile time in the next process.
  ~PipelineCache();
  // Thread-safe; the returned pipeline lives as long as the cache (the Context).
  const Pipeline& get(const PipelineDesc& desc);
  size_t size() const;

  // Writes the driver's cache data to the file (a temporary file, then renamed, so a reader
  // never sees half of one) when pipelines were created since it was read or written. Returns
  // the bytes written: 0 when nothing changed or no folder is configured.
  Result<uint64_t> save();
  // The cache file ("" when nothing persists).
  const std::filesystem::path& file() const { return file_; }
  // What creation found there: "loaded N bytes", "no file yet", or why the file was ignored.
  const std::string& load_note() const { return load_note_; }

 private:
  std::vector<uint8_t> read_file();

  Context& context_;
  mutable std::mutex mutex_;
  std::filesystem::path file_;
  std::string load_note_;
  bool dirty_ = false;
  OwnedPipelineCache cache_;
  std::map<std::string, std::unique_ptr<Pipeline>> pipelines_;
};

}  // namespace vkflow::rt
