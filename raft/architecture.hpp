// The RAFT architectures, described once: every convolution with its torchvision name, shape,
// stride, padding, norm, bias and activation, and the global dimensions. The weight loader
// derives the tensors a file must hold from it, the model walks it to build the device convs,
// and the tests compare it with torchvision. It is the only place where RAFT-large and
// RAFT-small differ.
#pragma once

#include <array>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "raft/ops.hpp"
#include "vkflow/types.hpp"

namespace vkflow::raft {

const std::array<Architecture, 2>& all_archs();

enum class Norm { kNone, kInstance, kBatch };  // instance norm has no parameters in RAFT

// Residual: two 3×3 convs; bottleneck: 1×1 to C/4, 3×3, 1×1 back to C.
enum class BlockKind { kResidual, kBottleneck };
// Convex: a learned 9-neighbour mask per 8×8 sub-pixel; bilinear: flow ×8, resized.
enum class Upsampling { kConvex, kBilinear };

struct ConvSpec {
  std::string name;  // torchvision's module name, e.g. "feature_encoder.convnormrelu.0"
  int out_c = 0, in_c = 0, kh = 0, kw = 0;
  int stride = 1, pad_y = 0, pad_x = 0;
  Norm norm = Norm::kNone;
  std::string batch_norm;  // Norm::kBatch: the BatchNorm2d module folded into this conv
  bool bias = true;
  Activation activation = Activation::kNone;  // applied after the norm
};

struct ResidualBlockSpec {
  int stride = 1;
  std::vector<ConvSpec> convs;         // the main path; one of them carries the stride
  std::optional<ConvSpec> downsample;  // the skip path's 1×1 strided projection
};

struct EncoderSpec {
  Norm norm = Norm::kNone;
  BlockKind block = BlockKind::kResidual;
  ConvSpec stem;                          // 7×7 stride 2
  std::vector<ResidualBlockSpec> blocks;  // three stages of two blocks (strides 1, 2, 2)
  ConvSpec output;                        // 1×1, no norm, no activation
};

struct MotionEncoderSpec {
  std::vector<ConvSpec> corr;  // the correlation branch: 1×1, then 3×3s
  ConvSpec flow1, flow2;       // the flow branch: 7×7, then 3×3
  ConvSpec out;                // over concat[corr, flow]; the raw flow is appended after it
};

// One ConvGRU: z and r read concat[h, x]; q reads concat[r·h, x].
struct GruPassSpec {
  ConvSpec z, r, q;
};

struct MaskPredictorSpec {
  ConvSpec hidden, out;
  float scale = 1.f;  // RAFT multiplies the mask logits by this
};

struct ArchitectureSpec {
  Architecture arch = Architecture::kSmall;
  int hidden_dim = 0, context_dim = 0;  // the context encoder's output, split in two
  int corr_levels = 0, corr_radius = 0;
  int feature_dim = 0;  // the feature encoder's output channels
  int motion_dim = 0;   // motion features including the 2 raw flow channels
  Upsampling upsampling = Upsampling::kBilinear;

  EncoderSpec feature_encoder, context_encoder;
  MotionEncoderSpec motion_encoder;
  std::vector<GruPassSpec> gru;  // applied in order, each with its own kernel
  ConvSpec flow_head1, flow_head2;
  std::optional<MaskPredictorSpec> mask_predictor;  // Upsampling::kConvex only

  std::vector<ConvSpec> convs;  // every conv above, in module order

  int corr_channels() const { return corr_levels * (2 * corr_radius + 1) * (2 * corr_radius + 1); }
};

const ArchitectureSpec& architecture(Architecture arch);
const std::vector<ConvSpec>& expected_convs(Architecture arch);  // architecture(arch).convs

}  // namespace vkflow::raft
