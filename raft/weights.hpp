// RAFT model weights from a vkflow safetensors file (written by weights/convert.py).
//
// Tensor names are torchvision 0.14's raft_large()/raft_small() state_dict keys, without
// num_batches_tracked. The loader knows the complete schema of each architecture and rejects
// any missing, unknown or misshapen tensor. Batch norm (large context encoder only) is stored
// un-folded in the file and folded into the preceding conv here, and nowhere else.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "runtime/error.hpp"

namespace vkflow::raft {

enum class Arch { kLarge, kSmall };
const char* to_string(Arch arch);  // "large" / "small", the spelling of __metadata__["arch"]

struct ConvLayer {
  int out_c = 0, in_c = 0, kh = 0, kw = 0;
  std::vector<float> weight;  // OIHW
  std::vector<float> bias;    // out_c values; zeros if the file has none
};

struct Weights {
  Arch arch = Arch::kLarge;
  std::map<std::string, std::string> metadata;
  // Key: the conv module's name, e.g. "feature_encoder.convnormrelu.0",
  // "update_block.recurrent_block.convgru1.convz", "mask_predictor.conv". BN folded in.
  std::map<std::string, ConvLayer> convs;

  const ConvLayer* find(const std::string& name) const;  // nullptr if absent
  size_t parameter_count() const;                        // conv weights + biases, after folding
};

// Errors: whatever st::read_safetensors reports (kIo, kFormat, kUnsupported); kFormat for a
// missing, unknown, misshapen or non-float tensor or an unknown arch; kInvalidArgument when the
// file's arch differs from `expected`.
Result<Weights> load_weights(const std::filesystem::path& file, std::optional<Arch> expected = {});
Result<Weights> load_weights(std::span<const uint8_t> bytes, std::optional<Arch> expected = {});

// Folds eval-mode batch norm into the preceding conv: scale = gamma / sqrt(var + eps),
// weight *= scale (per output channel), bias = (bias - mean) * scale + beta.
// kInvalidArgument (conv untouched) unless every span holds out_c values.
Status fold_batch_norm(ConvLayer& conv, std::span<const float> gamma, std::span<const float> beta,
                       std::span<const float> mean, std::span<const float> var, float eps = 1e-5f);

// One conv of the expected schema; norm is the batch-norm module folded into it, or empty.
struct ConvSpec {
  std::string name;
  int out_c, in_c, kh, kw;
  std::string norm;
};
std::vector<ConvSpec> expected_convs(Arch arch);

}  // namespace vkflow::raft
