#include "raft/model.hpp"

namespace vkflow::raft {
namespace {

// Uploads the loaded convs the architecture table names, with the table's stride, padding and
// activation.
class Builder {
 public:
  Builder(rt::Context& ctx, const Weights& weights) : ctx_(ctx), weights_(weights) {}

  const ConvLayer& layer(const ConvSpec& spec) const {
    const ConvLayer* l = weights_.find(spec.name);
    if (!l) fail(ErrorCode::kFormat, "weights have no conv '" + spec.name + "'");
    if (l->out_c != spec.out_c || l->in_c != spec.in_c || l->kh != spec.kh || l->kw != spec.kw)
      fail(ErrorCode::kFormat, "conv '" + spec.name + "' does not have the architecture's shape");
    return *l;
  }

  // With instance norm the conv runs bare and the norm pass applies the activation; otherwise
  // the activation is fused into the conv (batch norm is already folded into its weights).
  static Activation fused_activation(const ConvSpec& spec) {
    return spec.norm == Norm::kInstance ? Activation::kNone : spec.activation;
  }

  DeviceConv conv(const ConvSpec& spec, float scale = 1.f) const {
    const ConvLayer& l = layer(spec);
    std::vector<float> w = l.weight, b = l.bias;
    if (scale != 1.f) {
      for (float& v : w) v *= scale;
      for (float& v : b) v *= scale;
    }
    return make_conv(ctx_, w, b, l.out_c, l.in_c, l.kh, l.kw, spec.stride, spec.pad_y, spec.pad_x,
                     fused_activation(spec), spec.name);
  }

  // The conv with its input channels rearranged: input channel j of the result is channel
  // order[j] of the layer's, or zero where order[j] < 0.
  DeviceConv reordered(const ConvSpec& spec, const std::vector<int>& order) const {
    const ConvLayer& l = layer(spec);
    const size_t taps = size_t(l.kh) * l.kw;
    const int in_c = static_cast<int>(order.size());
    std::vector<float> w(size_t(l.out_c) * in_c * taps, 0.f);
    for (int o = 0; o < l.out_c; ++o)
      for (int j = 0; j < in_c; ++j)
        if (order[j] >= 0)
          std::copy_n(l.weight.begin() + (size_t(o) * l.in_c + order[j]) * taps, taps,
                      w.begin() + (size_t(o) * in_c + j) * taps);
    return make_conv(ctx_, w, l.bias, l.out_c, in_c, l.kh, l.kw, spec.stride, spec.pad_y,
                     spec.pad_x, fused_activation(spec), spec.name + ".kept");
  }

  // z and r read the same input: one conv with their output channels stacked.
  DeviceConv stacked(const ConvSpec& a, const ConvSpec& b) const {
    if (a.in_c != b.in_c || a.kh != b.kh || a.kw != b.kw || a.stride != b.stride ||
        a.activation != b.activation || a.norm != Norm::kNone || b.norm != Norm::kNone)
      fail(ErrorCode::kInternal, "convs '" + a.name + "' and '" + b.name + "' cannot be stacked");
    const ConvLayer& la = layer(a);
    const ConvLayer& lb = layer(b);
    std::vector<float> w = la.weight, bias = la.bias;
    w.insert(w.end(), lb.weight.begin(), lb.weight.end());
    bias.insert(bias.end(), lb.bias.begin(), lb.bias.end());
    return make_conv(ctx_, w, bias, la.out_c + lb.out_c, la.in_c, la.kh, la.kw, a.stride, a.pad_y,
                     a.pad_x, a.activation, a.name + "+" + b.name);
  }

  Encoder encoder(const EncoderSpec& spec) const {
    Encoder e;
    e.norm = spec.norm == Norm::kInstance ? EncoderNorm::kInstance : EncoderNorm::kFoldedOrNone;
    e.stem = conv(spec.stem);
    for (const ResidualBlockSpec& block : spec.blocks) {
      ResidualBlock rb;
      rb.stride = block.stride;
      for (const ConvSpec& c : block.convs) rb.convs.push_back(conv(c));
      rb.out_c = rb.convs.back().out_c;
      if (block.downsample) {
        rb.has_skip = true;
        rb.skip = conv(*block.downsample);
      }
      e.blocks.push_back(std::move(rb));
    }
    e.output = conv(spec.output);
    return e;
  }

 private:
  rt::Context& ctx_;
  const Weights& weights_;
};

}  // namespace

ModelConfig ModelConfig::for_arch(Architecture arch) {
  const ArchitectureSpec& a = architecture(arch);
  ModelConfig c;
  c.arch = arch;
  c.hidden_dim = a.hidden_dim;
  c.context_dim = a.context_dim;
  c.corr_levels = a.corr_levels;
  c.corr_radius = a.corr_radius;
  c.feature_dim = a.feature_dim;
  c.convex_upsampling = a.upsampling == Upsampling::kConvex;
  return c;
}

Result<std::shared_ptr<const Model>> Model::create(std::shared_ptr<rt::Context> context,
                                                   const Weights& weights, Precision precision) {
  return capture([&]() -> std::shared_ptr<const Model> {
    if (!context) fail(ErrorCode::kInvalidArgument, "Model::create: no context");
    if (precision == Precision::kFp16 && !context->info().storage_16bit)
      fail(ErrorCode::kUnsupported, "fp16 needs 16-bit storage (storageBuffer16BitAccess), which " +
                                        context->info().name + " does not offer");
    const ArchitectureSpec& a = architecture(weights.arch);
    std::shared_ptr<Model> m(new Model());
    m->context_ = context;
    m->config_ = ModelConfig::for_arch(weights.arch);
    m->precision_ = precision;
    Builder b(*context, weights);
    m->feature_ = b.encoder(a.feature_encoder);
    m->context_enc_ = b.encoder(a.context_encoder);

    UpdateBlock& u = m->update_;
    for (const ConvSpec& c : a.motion_encoder.corr) u.corr_convs.push_back(b.conv(c));
    u.flow_conv1 = b.conv(a.motion_encoder.flow1);
    u.flow_conv2 = b.conv(a.motion_encoder.flow2);
    u.motion_conv = b.conv(a.motion_encoder.out);
    // q's input is [r·h, context, motion]; kept Winograd input order: [context, motion, zeros
    // to a block of 4, r·h].
    std::vector<int> kept_order;
    for (int c = 0; c < a.context_dim + a.motion_dim; ++c) kept_order.push_back(a.hidden_dim + c);
    while (kept_order.size() % 4 != 0) kept_order.push_back(-1);
    for (int c = 0; c < a.hidden_dim; ++c) kept_order.push_back(c);
    for (const GruPassSpec& pass : a.gru) {
      UpdateBlock::GruPass p{b.stacked(pass.z, pass.r), b.conv(pass.q), {}};
      if (p.q.tiling.algorithm == ConvAlgorithm::kWinograd)
        p.q_kept = b.reordered(pass.q, kept_order);
      u.gru.push_back(std::move(p));
    }
    u.flow_head1 = b.conv(a.flow_head1);
    u.flow_head2 = b.conv(a.flow_head2);
    if (a.mask_predictor) {
      m->mask_.conv1 = b.conv(a.mask_predictor->hidden);
      m->mask_.conv2 = b.conv(a.mask_predictor->out, a.mask_predictor->scale);
    }
    return m;
  });
}

}  // namespace vkflow::raft
