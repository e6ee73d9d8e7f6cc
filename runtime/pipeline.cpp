#include "runtime/pipeline.hpp"

#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <system_error>

#include "runtime/context.hpp"

namespace vkflow::rt {
namespace {

std::string env_text(const char* name) {
  const char* v = std::getenv(name);
  return v ? std::string(v) : std::string();
}

uint32_t read_u32(std::span<const uint8_t> data, size_t at) {
  uint32_t v;
  std::memcpy(&v, data.data() + at, sizeof v);
  return v;
}

std::string cache_key(const PipelineDesc& d) {
  // Appended piece by piece: g++ 12 warns (-Wrestrict, a false positive) on `"," + to_string`.
  std::string key = d.shader;
  auto field = [&key](char separator, uint32_t value) {
    key += separator;
    key += std::to_string(value);
  };
  field('|', d.texel_bindings);
  field('|', d.workgroup[0]);
  field(',', d.workgroup[1]);
  field(',', d.workgroup[2]);
  for (uint32_t c : d.constants) field(',', c);
  return key;
}

}  // namespace

std::filesystem::path default_pipeline_cache_dir() {
  if (auto dir = env_text("VKFLOW_PIPELINE_CACHE_DIR"); !dir.empty()) return dir;
  if (auto xdg = env_text("XDG_CACHE_HOME"); !xdg.empty())
    return std::filesystem::path(xdg) / "vkflow";
  if (auto home = env_text("HOME"); !home.empty())
    return std::filesystem::path(home) / ".cache" / "vkflow";
  return {};
}

std::filesystem::path pipeline_cache_file(const std::filesystem::path& dir,
                                          const DeviceInfo& device) {
  char ids[32];
  std::snprintf(ids, sizeof ids, "%04x-%04x-", device.vendor_id, device.device_id);
  std::string name = "pipelines-";
  name += ids;
  for (uint8_t b : device.pipeline_cache_uuid) {
    char hex[3];
    std::snprintf(hex, sizeof hex, "%02x", b);
    name += hex;
  }
  name += ".bin";
  return dir / name;
}

std::string pipeline_cache_mismatch(std::span<const uint8_t> data, const DeviceInfo& device) {
  // VkPipelineCacheHeaderVersionOne: headerSize, headerVersion, vendorID, deviceID (4 bytes
  // each), then pipelineCacheUUID.
  constexpr size_t kHeaderBytes = 16 + VK_UUID_SIZE;
  if (data.size() < kHeaderBytes)
    return std::to_string(data.size()) + " bytes, shorter than a pipeline cache header";
  const uint32_t header_size = read_u32(data, 0);
  if (header_size < kHeaderBytes || header_size > data.size())
    return "header size " + std::to_string(header_size) + " does not fit the " +
           std::to_string(data.size()) + "-byte file";
  if (read_u32(data, 4) != VK_PIPELINE_CACHE_HEADER_VERSION_ONE)
    return "header version " + std::to_string(read_u32(data, 4)) + " is not 1";
  if (read_u32(data, 8) != device.vendor_id || read_u32(data, 12) != device.device_id)
    return "written for another device";
  if (std::memcmp(data.data() + 16, device.pipeline_cache_uuid.data(), VK_UUID_SIZE) != 0)
    return "written by another driver build";
  return "";
}

PipelineCache::PipelineCache(Context& context) : context_(context) {
  if (!context_.options().pipeline_cache_dir.empty() && env_text("VKFLOW_PIPELINE_CACHE") != "0")
    file_ = pipeline_cache_file(context_.options().pipeline_cache_dir, context_.info());
  const std::vector<uint8_t> initial = read_file();
  VkPipelineCacheCreateInfo ci{VK_STRUCTURE_TYPE_PIPELINE_CACHE_CREATE_INFO};
  ci.initialDataSize = initial.size();
  ci.pInitialData = initial.empty() ? nullptr : initial.data();
  VkPipelineCache cache = VK_NULL_HANDLE;
  vk_check(vkCreatePipelineCache(context_.device(), &ci, nullptr, &cache), "vkCreatePipelineCache");
  cache_ = own<VkPipelineCache, vkDestroyPipelineCache>(context_.device(), cache);
}

std::vector<uint8_t> PipelineCache::read_file() {
  if (file_.empty()) {
    load_note_ = "not kept between processes (no folder, or VKFLOW_PIPELINE_CACHE=0)";
    return {};
  }
  std::error_code ec;
  const auto status = std::filesystem::status(file_, ec);
  if (ec || !std::filesystem::exists(status)) {
    load_note_ = "no file yet";
    return {};
  }
  dirty_ = true;  // whatever is wrong with the file, the next save replaces it
  if (!std::filesystem::is_regular_file(status)) {
    load_note_ = "ignored " + file_.string() + ": not a regular file";
    return {};
  }
  const uint64_t bytes = std::filesystem::file_size(file_, ec);
  if (ec || bytes > kMaxPipelineCacheFileBytes) {
    load_note_ =
        "ignored " + file_.string() + ": " +
        (ec ? ec.message() : std::to_string(bytes) + " bytes is more than any driver writes");
    return {};
  }
  std::vector<uint8_t> data(bytes);
  std::ifstream in(file_, std::ios::binary);
  if (!in.read(reinterpret_cast<char*>(data.data()), static_cast<std::streamsize>(bytes))) {
    load_note_ = "ignored " + file_.string() + ": could not be read";
    return {};
  }
  if (auto why = pipeline_cache_mismatch(data, context_.info()); !why.empty()) {
    load_note_ = "ignored " + file_.string() + ": " + why;
    return {};
  }
  dirty_ = false;
  load_note_ = "loaded " + std::to_string(bytes) + " bytes";
  return data;
}

Result<uint64_t> PipelineCache::save() {
  return capture([&]() -> uint64_t {
    std::lock_guard lock(mutex_);
    if (file_.empty() || !dirty_) return 0;
    VkDevice device = context_.device();
    size_t bytes = 0;
    vk_check(vkGetPipelineCacheData(device, cache_.get(), &bytes, nullptr),
             "vkGetPipelineCacheData");
    std::vector<uint8_t> data(bytes);
    vk_check(vkGetPipelineCacheData(device, cache_.get(), &bytes, data.data()),
             "vkGetPipelineCacheData");
    data.resize(bytes);

    std::error_code ec;
    std::filesystem::create_directories(file_.parent_path(), ec);
    if (ec)
      fail(ErrorCode::kIo, "cannot create the pipeline cache folder " +
                               file_.parent_path().string() + ": " + ec.message());
    // Unique per process, so that two processes saving at once each rename a whole file.
    std::filesystem::path temporary = file_;
    temporary += ".tmp" + std::to_string(::getpid());
    {
      std::ofstream out(temporary, std::ios::binary | std::ios::trunc);
      out.write(reinterpret_cast<const char*>(data.data()), static_cast<std::streamsize>(bytes));
      out.close();
      if (!out) {
        std::filesystem::remove(temporary, ec);
        fail(ErrorCode::kIo,
             "cannot write the pipeline cache " + temporary.string() + ": " + std::strerror(errno));
      }
    }
    std::filesystem::rename(temporary, file_, ec);
    if (ec) {
      std::error_code ignored;
      std::filesystem::remove(temporary, ignored);
      fail(ErrorCode::kIo,
           "cannot replace the pipeline cache " + file_.string() + ": " + ec.message());
    }
    dirty_ = false;
    return bytes;
  });
}

PipelineCache::~PipelineCache() {
  (void)save();
}

size_t PipelineCache::size() const {
  std::lock_guard lock(mutex_);
  return pipelines_.size();
}

const Pipeline& PipelineCache::get(const PipelineDesc& desc) {
  const std::string key = cache_key(desc);
  std::lock_guard lock(mutex_);
  if (auto it = pipelines_.find(key); it != pipelines_.end()) return *it->second;

  const auto& info = context_.info();
  if (desc.push_constant_bytes > info.max_push_constants_size)
    fail(ErrorCode::kUnsupported, desc.shader + ": " + std::to_string(desc.push_constant_bytes) +
                                      " bytes of push constants exceed the device's " +
                                      std::to_string(info.max_push_constants_size));
  const uint32_t invocations = desc.workgroup[0] * desc.workgroup[1] * desc.workgroup[2];
  if (invocations > info.max_workgroup_invocations)
    fail(ErrorCode::kUnsupported, desc.shader + ": workgroup of " + std::to_string(invocations) +
                                      " invocations exceeds the device's " +
                                      std::to_string(info.max_workgroup_invocations));

  VkDevice device = context_.device();
  auto p = std::make_unique<Pipeline>();
  p->desc_ = desc;
  p->key_ = key;

  VkShaderModuleCreateInfo smci{VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO};
  smci.codeSize = desc.spirv.size_bytes();
  smci.pCode = desc.spirv.data();
  VkShaderModule module = VK_NULL_HANDLE;
  vk_check(vkCreateShaderModule(device, &smci, nullptr, &module), "vkCreateShaderModule");
  p->module_ = own<VkShaderModule, vkDestroyShaderModule>(device, module);

  std::vector<VkDescriptorSetLayoutBinding> bindings(desc.bindings);
  for (uint32_t i = 0; i < desc.bindings; ++i)
    bindings[i] = {i,
                   (desc.texel_bindings >> i) & 1u ? VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER
                                                   : VK_DESCRIPTOR_TYPE_STORAGE_BUFFER,
                   1, VK_SHADER_STAGE_COMPUTE_BIT, nullptr};
  VkDescriptorSetLayoutCreateInfo slci{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_LAYOUT_CREATE_INFO};
  slci.bindingCount = desc.bindings;
  slci.pBindings = bindings.data();
  VkDescriptorSetLayout set_layout = VK_NULL_HANDLE;
  vk_check(vkCreateDescriptorSetLayout(device, &slci, nullptr, &set_layout),
           "vkCreateDescriptorSetLayout");
  p->set_layout_ = own<VkDescriptorSetLayout, vkDestroyDescriptorSetLayout>(device, set_layout);

  VkPushConstantRange range{VK_SHADER_STAGE_COMPUTE_BIT, 0, desc.push_constant_bytes};
  VkPipelineLayoutCreateInfo plci{VK_STRUCTURE_TYPE_PIPELINE_LAYOUT_CREATE_INFO};
  plci.setLayoutCount = 1;
  plci.pSetLayouts = &set_layout;
  plci.pushConstantRangeCount = desc.push_constant_bytes ? 1 : 0;
  plci.pPushConstantRanges = &range;
  VkPipelineLayout layout = VK_NULL_HANDLE;
  vk_check(vkCreatePipelineLayout(device, &plci, nullptr, &layout), "vkCreatePipelineLayout");
  p->layout_ = own<VkPipelineLayout, vkDestroyPipelineLayout>(device, layout);

  std::vector<uint32_t> values;
  values.insert(values.end(), desc.workgroup.begin(), desc.workgroup.end());
  values.insert(values.end(), desc.constants.begin(), desc.constants.end());
  std::vector<VkSpecializationMapEntry> entries(values.size());
  for (uint32_t i = 0; i < values.size(); ++i)
    entries[i] = {i, i * static_cast<uint32_t>(sizeof(uint32_t)), sizeof(uint32_t)};
  VkSpecializationInfo spec{static_cast<uint32_t>(entries.size()), entries.data(),
                            values.size() * sizeof(uint32_t), values.data()};

  VkComputePipelineCreateInfo cpci{VK_STRUCTURE_TYPE_COMPUTE_PIPELINE_CREATE_INFO};
  cpci.stage = {VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO};
  cpci.stage.stage = VK_SHADER_STAGE_COMPUTE_BIT;
  cpci.stage.module = module;
  cpci.stage.pName = "main";
  cpci.stage.pSpecializationInfo = &spec;
  cpci.layout = layout;
  VkPipeline pipeline = VK_NULL_HANDLE;
  vk_check(vkCreateComputePipelines(device, cache_.get(), 1, &cpci, nullptr, &pipeline),
           ("vkCreateComputePipelines(" + desc.shader + ")").c_str());
  p->pipeline_ = own<VkPipeline, vkDestroyPipeline>(device, pipeline);

  dirty_ = true;
  auto& slot = pipelines_[key];
  slot = std::move(p);
  return *slot;
}

}  // namespace vkflow::rt
