#include "raft/architecture.hpp"

namespace vkflow::raft {
namespace {

// --- the two tables ----------------------------------------------------------------------
//
// What distinguishes the variants, in torchvision 0.14's raft_large() / raft_small() terms.
// Everything else (names, strides, paddings, activations, which convs have a bias) is RAFT's
// structure, shared by both and spelled out once in `expand` below.

struct EncoderTable {
  Norm norm;
  BlockKind block;
  int stem;                   // channels of the 7×7 stride-2 stem
  std::array<int, 3> stages;  // channels of the three residual stages
  int out;                    // channels of the final 1×1 conv
};

struct KernelTable {
  int out_c, kh, kw;
};

struct ArchitectureTable {
  Architecture arch;
  int hidden_dim, context_dim;
  int corr_levels, corr_radius;
  EncoderTable feature_encoder, context_encoder;
  std::vector<KernelTable> corr_convs;  // the motion encoder's correlation branch
  std::array<KernelTable, 2> flow_convs;
  int motion_dim;
  std::vector<std::array<int, 2>> gru_kernels;  // (kh, kw) of each GRU pass
  int flow_head_hidden;
  Upsampling upsampling;
  int mask_hidden;  // Upsampling::kConvex only
};

ArchitectureTable large_table() {
  return {.arch = Architecture::kLarge,
          .hidden_dim = 128,
          .context_dim = 128,
          .corr_levels = 4,
          .corr_radius = 4,
          .feature_encoder = {Norm::kInstance, BlockKind::kResidual, 64, {64, 96, 128}, 256},
          .context_encoder = {Norm::kBatch, BlockKind::kResidual, 64, {64, 96, 128}, 128 + 128},
          .corr_convs = {{256, 1, 1}, {192, 3, 3}},
          .flow_convs = {{{128, 7, 7}, {64, 3, 3}}},
          .motion_dim = 128,
          .gru_kernels = {{1, 5}, {5, 1}},
          .flow_head_hidden = 256,
          .upsampling = Upsampling::kConvex,
          .mask_hidden = 256};
}

ArchitectureTable small_table() {
  return {.arch = Architecture::kSmall,
          .hidden_dim = 96,
          .context_dim = 64,
          .corr_levels = 4,
          .corr_radius = 3,
          .feature_encoder = {Norm::kInstance, BlockKind::kBottleneck, 32, {32, 64, 96}, 128},
          .context_encoder = {Norm::kNone, BlockKind::kBottleneck, 32, {32, 64, 96}, 96 + 64},
          .corr_convs = {{96, 1, 1}},
          .flow_convs = {{{64, 7, 7}, {32, 3, 3}}},
          .motion_dim = 82,
          .gru_kernels = {{3, 3}},
          .flow_head_hidden = 128,
          .upsampling = Upsampling::kBilinear,
          .mask_hidden = 0};
}

// --- RAFT's structure --------------------------------------------------------------------

// Every conv in torchvision's RAFT has a bias (Conv2dNormActivation is given bias=True or has
// no norm; nn.Conv2d defaults to one), and pads to keep the size ("same" for odd kernels).
ConvSpec conv(std::string name, int out_c, int in_c, int kh, int kw, Activation activation,
              int stride = 1) {
  return {.name = std::move(name),
          .out_c = out_c,
          .in_c = in_c,
          .kh = kh,
          .kw = kw,
          .stride = stride,
          .pad_y = kh / 2,
          .pad_x = kw / 2,
          .norm = Norm::kNone,
          .batch_norm = {},
          .bias = true,
          .activation = activation};
}

// torchvision's Conv2dNormActivation "<unit>": ".0" is the conv, ".1" the norm, then the ReLU.
ConvSpec conv_norm(const std::string& unit, Norm norm, int out_c, int in_c, int k,
                   Activation activation, int stride = 1) {
  ConvSpec spec = conv(unit + ".0", out_c, in_c, k, k, activation, stride);
  spec.norm = norm;
  if (norm == Norm::kBatch) spec.batch_norm = unit + ".1";
  return spec;
}

EncoderSpec expand_encoder(const std::string& prefix, const EncoderTable& table) {
  EncoderSpec e;
  e.norm = table.norm;
  e.block = table.block;
  e.stem = conv_norm(prefix + ".convnormrelu", table.norm, table.stem, 3, 7, Activation::kRelu, 2);
  const int stage_strides[3] = {1, 2, 2};
  int in_c = table.stem;
  for (int stage = 0; stage < 3; ++stage) {
    const int width = table.stages[stage];
    for (int index = 0; index < 2; ++index) {
      const std::string name =
          prefix + ".layer" + std::to_string(stage + 1) + "." + std::to_string(index);
      auto unit = [&](int i) { return name + ".convnormrelu" + std::to_string(i); };
      ResidualBlockSpec block;
      block.stride = index == 0 ? stage_strides[stage] : 1;
      const Activation relu = Activation::kRelu;
      if (table.block == BlockKind::kBottleneck) {  // the 3×3 carries the stride
        const int inner = width / 4;
        block.convs = {conv_norm(unit(1), table.norm, inner, in_c, 1, relu),
                       conv_norm(unit(2), table.norm, inner, inner, 3, relu, block.stride),
                       conv_norm(unit(3), table.norm, width, inner, 1, relu)};
      } else {  // the first 3×3 carries the stride
        block.convs = {conv_norm(unit(1), table.norm, width, in_c, 3, relu, block.stride),
                       conv_norm(unit(2), table.norm, width, width, 3, relu)};
      }
      if (block.stride != 1)
        block.downsample = conv_norm(name + ".downsample", table.norm, width, in_c, 1,
                                     Activation::kNone, block.stride);
      e.blocks.push_back(std::move(block));
      in_c = width;
    }
  }
  e.output = conv(prefix + ".conv", table.out, in_c, 1, 1, Activation::kNone);
  return e;
}

ArchitectureSpec expand(const ArchitectureTable& table) {
  ArchitectureSpec a;
  a.arch = table.arch;
  a.hidden_dim = table.hidden_dim;
  a.context_dim = table.context_dim;
  a.corr_levels = table.corr_levels;
  a.corr_radius = table.corr_radius;
  a.feature_dim = table.feature_encoder.out;
  a.motion_dim = table.motion_dim;
  a.upsampling = table.upsampling;

  a.feature_encoder = expand_encoder("feature_encoder", table.feature_encoder);
  a.context_encoder = expand_encoder("context_encoder", table.context_encoder);

  const std::string motion = "update_block.motion_encoder.";
  const Activation relu = Activation::kRelu;
  int corr_c = a.corr_channels();
  for (size_t i = 0; i < table.corr_convs.size(); ++i) {
    const KernelTable& k = table.corr_convs[i];
    a.motion_encoder.corr.push_back(conv(motion + "convcorr" + std::to_string(i + 1) + ".0",
                                         k.out_c, corr_c, k.kh, k.kw, relu));
    corr_c = k.out_c;
  }
  const auto& [flow1, flow2] = table.flow_convs;
  a.motion_encoder.flow1 = conv(motion + "convflow1.0", flow1.out_c, 2, flow1.kh, flow1.kw, relu);
  a.motion_encoder.flow2 =
      conv(motion + "convflow2.0", flow2.out_c, flow1.out_c, flow2.kh, flow2.kw, relu);
  a.motion_encoder.out =
      conv(motion + "conv.0", table.motion_dim - 2, corr_c + flow2.out_c, 3, 3, relu);

  // Each GRU pass reads concat[h, context, motion].
  const int gru_in = a.hidden_dim + a.context_dim + a.motion_dim;
  for (size_t p = 0; p < table.gru_kernels.size(); ++p) {
    const auto [kh, kw] = table.gru_kernels[p];
    const std::string g = "update_block.recurrent_block.convgru" + std::to_string(p + 1) + ".";
    a.gru.push_back({conv(g + "convz", a.hidden_dim, gru_in, kh, kw, Activation::kSigmoid),
                     conv(g + "convr", a.hidden_dim, gru_in, kh, kw, Activation::kSigmoid),
                     conv(g + "convq", a.hidden_dim, gru_in, kh, kw, Activation::kTanh)});
  }

  a.flow_head1 =
      conv("update_block.flow_head.conv1", table.flow_head_hidden, a.hidden_dim, 3, 3, relu);
  a.flow_head2 =
      conv("update_block.flow_head.conv2", 2, table.flow_head_hidden, 3, 3, Activation::kNone);

  if (table.upsampling == Upsampling::kConvex) {
    const int mask_channels = 9 * 8 * 8;  // 9 neighbours for each of the 8×8 sub-pixels
    a.mask_predictor = MaskPredictorSpec{
        .hidden = conv("mask_predictor.convrelu.0", table.mask_hidden, a.hidden_dim, 3, 3, relu),
        .out =
            conv("mask_predictor.conv", mask_channels, table.mask_hidden, 1, 1, Activation::kNone),
        .scale = 0.25f};
  }

  // The flat list, in the order of torchvision's modules.
  for (const EncoderSpec* e : {&a.feature_encoder, &a.context_encoder}) {
    a.convs.push_back(e->stem);
    for (const auto& block : e->blocks) {
      a.convs.insert(a.convs.end(), block.convs.begin(), block.convs.end());
      if (block.downsample) a.convs.push_back(*block.downsample);
    }
    a.convs.push_back(e->output);
  }
  const MotionEncoderSpec& m = a.motion_encoder;
  a.convs.insert(a.convs.end(), m.corr.begin(), m.corr.end());
  a.convs.insert(a.convs.end(), {m.flow1, m.flow2, m.out});
  for (const auto& pass : a.gru) a.convs.insert(a.convs.end(), {pass.z, pass.r, pass.q});
  a.convs.insert(a.convs.end(), {a.flow_head1, a.flow_head2});
  if (a.mask_predictor)
    a.convs.insert(a.convs.end(), {a.mask_predictor->hidden, a.mask_predictor->out});
  return a;
}

}  // namespace

const std::array<Architecture, 2>& all_archs() {
  static constexpr std::array<Architecture, 2> archs = {Architecture::kLarge, Architecture::kSmall};
  return archs;
}

const ArchitectureSpec& architecture(Architecture arch) {
  // Built on first use and immutable afterwards (thread-safe static initialisation).
  static const ArchitectureSpec large = expand(large_table());
  static const ArchitectureSpec small = expand(small_table());
  return arch == Architecture::kLarge ? large : small;
}

const std::vector<ConvSpec>& expected_convs(Architecture arch) {
  return architecture(arch).convs;
}

}  // namespace vkflow::raft
