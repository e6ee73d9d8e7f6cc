// RAFT's modules on the device, built once from loaded weights and shared (read-only) by every
// estimator that runs on the same context.
#pragma once

#include <memory>
#include <vector>

#include "raft/architecture.hpp"
#include "raft/ops.hpp"
#include "raft/weights.hpp"

namespace vkflow::raft {

// The global dimensions of the loaded architecture (raft/architecture.hpp).
struct ModelConfig {
  Architecture arch = Architecture::kSmall;
  int hidden_dim = 0, context_dim = 0;
  int corr_levels = 0, corr_radius = 0;
  int feature_dim = 0;
  bool convex_upsampling = false;  // learned mask, or bilinear ×8
  static ModelConfig for_arch(Architecture arch);
  int corr_channels() const { return corr_levels * (2 * corr_radius + 1) * (2 * corr_radius + 1); }
  // Motion features including the 2 raw flow channels.
  int motion_dim() const { return architecture(arch).motion_dim; }
};

// How an encoder normalises after each conv: instance norm as its own pass, or nothing to do
// (batch norm is folded into the conv's weights, or the encoder has no norm).
enum class EncoderNorm { kInstance, kFoldedOrNone };

// One residual block: two 3×3 convs, or a bottleneck 1×1, 3×3, 1×1 (BlockKind).
struct ResidualBlock {
  std::vector<DeviceConv>
      convs;              // the main path, in order; the first strided conv carries the stride
  bool has_skip = false;  // a 1×1 strided projection of the input
  DeviceConv skip;
  int out_c = 0, stride = 1;
};

struct Encoder {
  EncoderNorm norm = EncoderNorm::kInstance;
  DeviceConv stem;  // 7×7 stride 2
  std::vector<ResidualBlock> blocks;
  DeviceConv output;  // 1×1, no norm
};

struct UpdateBlock {
  // Motion encoder.
  std::vector<DeviceConv> corr_convs;  // 1×1, then 3×3s
  DeviceConv flow_conv1, flow_conv2, motion_conv;
  // GRU: one pass per GruPassSpec (3×3, or 1×5 then 5×1). z and r share one conv.
  struct GruPass {
    DeviceConv zr, q;
    // q with its input channels as the kept Winograd input holds them (update_block.cpp):
    // [context, motion, zeros up to a block, r·h]. Empty unless q runs as Winograd.
    DeviceConv q_kept;
  };
  std::vector<GruPass> gru;
  DeviceConv flow_head1, flow_head2;
};

struct MaskHead {
  DeviceConv conv1, conv2;  // conv2 carries MaskPredictorSpec::scale (×0.25: exact)
};

class Model {
 public:
  // Uploads every conv of `weights` to the context's device.
  // kFp16 needs the device's 16-bit storage (DeviceInfo::storage_16bit).
  static Result<std::shared_ptr<const Model>> create(std::shared_ptr<rt::Context> context,
                                                     const Weights& weights,
                                                     Precision precision = Precision::kFp32);

  rt::Context& context() const { return *context_; }
  const ModelConfig& config() const { return config_; }
  Precision precision() const { return precision_; }
  const Encoder& feature_encoder() const { return feature_; }
  const Encoder& context_encoder() const { return context_enc_; }
  const UpdateBlock& update_block() const { return update_; }
  const MaskHead& mask_head() const { return mask_; }

 private:
  Model() = default;
  std::shared_ptr<rt::Context> context_;
  ModelConfig config_;
  Precision precision_ = Precision::kFp32;
  Encoder feature_, context_enc_;
  UpdateBlock update_;
  MaskHead mask_;
};

}  // namespace vkflow::raft
