#include "runtime/pipeline.hpp"

#include "runtime/context.hpp"

namespace vkflow::rt {
namespace {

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

PipelineCache::PipelineCache(Context& context) : context_(context) {
  VkPipelineCacheCreateInfo ci{VK_STRUCTURE_TYPE_PIPELINE_CACHE_CREATE_INFO};
  VkPipelineCache cache = VK_NULL_HANDLE;
  vk_check(vkCreatePipelineCache(context_.device(), &ci, nullptr, &cache), "vkCreatePipelineCache");
  cache_ = own<VkPipelineCache, vkDestroyPipelineCache>(context_.device(), cache);
}

PipelineCache::~PipelineCache() = default;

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

  auto& slot = pipelines_[key];
  slot = std::move(p);
  return *slot;
}

}  // namespace vkflow::rt
