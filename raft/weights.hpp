// RAFT model weights from a vkflow safetensors file (written by weights/convert.py).
//
// Tensor names are torchvision 0.14's raft_large()/raft_small() state_dict keys, without
// num_batches_tracked. The tensors a file must hold come from the architecture table
// (raft/architecture.hpp): every conv's weight, its bias where the conv has one, and the four
// parameters of each batch norm. Any missing, unknown or misshapen tensor is rejected. Batch
// norm is stored un-folded in the file and folded into the preceding conv here, and nowhere
// else.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "raft/architecture.hpp"
#include "runtime/error.hpp"

namespace vkflow::raft {

struct ConvLayer {
  int out_c = 0, in_c = 0, kh = 0, kw = 0;
  std::vector<float> weight;  // OIHW
  std::vector<float> bias;    // out_c values (zeros for a conv without a bias)
};

struct Weights {
  Architecture arch = Architecture::kSmall;
  std::map<std::string, std::string> metadata;
  // Key: the conv module's name, e.g. "feature_encoder.convnormrelu.0",
  // "update_block.recurrent_block.convgru1.convz", "mask_predictor.conv". BN folded in.
  std::map<std::string, ConvLayer> convs;

  const ConvLayer* find(const std::string& name) const;  // nullptr if absent
  size_t parameter_count() const;                        // conv weights + biases, after folding
};

// The largest |value| a weight file may hold. The official RAFT-small checkpoint peaks at 5.4
// and weights/default.safetensors at 1.5; 1e4 leaves three orders of magnitude for other
// trainings and batch-norm running variances while refusing the 1e30-style values of a
// corrupted or hostile file.
inline constexpr float kMaxWeightMagnitude = 1e4f;

// Errors: whatever st::read_safetensors reports (kIo, kFormat, kUnsupported); kFormat for a
// missing, unknown, misshapen or non-float tensor, an unknown arch, or a value that is not
// finite, exceeds kMaxWeightMagnitude or is a negative batch-norm variance (the message names
// the tensor, the element's index and its value); kInvalidArgument when the
// file's arch differs from `expected`.
Result<Weights> load_weights(const std::filesystem::path& file,
                             std::optional<Architecture> expected = {});
Result<Weights> load_weights(std::span<const uint8_t> bytes,
                             std::optional<Architecture> expected = {});

// Folds eval-mode batch norm into the preceding conv: scale = gamma / sqrt(var + eps),
// weight *= scale (per output channel), bias = (bias - mean) * scale + beta.
// kInvalidArgument (conv untouched) unless every span holds out_c values.
Status fold_batch_norm(ConvLayer& conv, std::span<const float> gamma, std::span<const float> beta,
                       std::span<const float> mean, std::span<const float> var, float eps = 1e-5f);

// Every tensor a weight file of `arch` must hold (and the only ones it may), with its shape.
std::map<std::string, std::vector<int64_t>> expected_tensors(Architecture arch);

}  // namespace vkflow::raft
