#include "raft/model.hpp"

namespace vkflow::raft {
namespace {

class Builder {
 public:
  Builder(rt::Context& ctx, const Weights& weights) : ctx_(ctx), weights_(weights) {}

  const ConvLayer& layer(const std::string& name) const {
    const ConvLayer* l = weights_.find(name);
    if (!l) fail(ErrorCode::kFormat, "weights have no conv '" + name + "'");
    return *l;
  }

  DeviceConv conv(const std::string& name, int stride, Activation act, float scale = 1.f) const {
    const ConvLayer& l = layer(name);
    std::vector<float> w = l.weight, b = l.bias;
    if (scale != 1.f) {
      for (float& v : w) v *= scale;
      for (float& v : b) v *= scale;
    }
    return make_conv(ctx_, w, b, l.out_c, l.in_c, l.kh, l.kw, stride, l.kh / 2, l.kw / 2, act,
                     name);
  }

  // z and r read the same input: one conv with their output channels stacked.
  DeviceConv stacked(const std::string& a, const std::string& b, Activation act) const {
    const ConvLayer& la = layer(a);
    const ConvLayer& lb = layer(b);
    std::vector<float> w = la.weight, bias = la.bias;
    w.insert(w.end(), lb.weight.begin(), lb.weight.end());
    bias.insert(bias.end(), lb.bias.begin(), lb.bias.end());
    return make_conv(ctx_, w, bias, la.out_c + lb.out_c, la.in_c, la.kh, la.kw, 1, la.kh / 2,
                     la.kw / 2, act, a + "+" + b);
  }

  Encoder encoder(const std::string& prefix, Arch arch, EncoderNorm norm) const {
    Encoder e;
    e.norm = norm;
    // With instance norm the conv runs bare and the norm applies the ReLU; otherwise the ReLU
    // is fused into the conv (batch norm is already folded into its weights).
    const Activation act = norm == EncoderNorm::kInstance ? Activation::kNone : Activation::kRelu;
    e.stem = conv(prefix + ".convnormrelu.0", 2, act);
    const int strides[3] = {1, 2, 2};
    for (int stage = 0; stage < 3; ++stage) {
      for (int b = 0; b < 2; ++b) {
        const std::string block =
            prefix + ".layer" + std::to_string(stage + 1) + "." + std::to_string(b);
        ResidualBlock rb;
        rb.stride = b == 0 ? strides[stage] : 1;
        const int convs = arch == Arch::kLarge ? 2 : 3;
        for (int c = 0; c < convs; ++c) {
          // Large: the first 3×3 carries the stride; small: the middle 3×3 does.
          const bool strided = arch == Arch::kLarge ? c == 0 : c == 1;
          rb.convs.push_back(conv(block + ".convnormrelu" + std::to_string(c + 1) + ".0",
                                  strided ? rb.stride : 1, act));
        }
        rb.out_c = rb.convs.back().out_c;
        if (rb.stride != 1) {
          rb.has_skip = true;
          rb.skip = conv(block + ".downsample.0", rb.stride, Activation::kNone);
        }
        e.blocks.push_back(std::move(rb));
      }
    }
    e.output = conv(prefix + ".conv", 1, Activation::kNone);
    return e;
  }

 private:
  rt::Context& ctx_;
  const Weights& weights_;
};

}  // namespace

ModelConfig ModelConfig::for_arch(Arch arch) {
  ModelConfig c;
  c.arch = arch;
  if (arch == Arch::kLarge) {
    c.hidden_dim = 128;
    c.context_dim = 128;
    c.corr_radius = 4;
    c.feature_dim = 256;
    c.convex_upsampling = true;
  }
  return c;
}

Result<std::shared_ptr<const Model>> Model::create(std::shared_ptr<rt::Context> context,
                                                   const Weights& weights) {
  return capture([&]() -> std::shared_ptr<const Model> {
    if (!context) fail(ErrorCode::kInvalidArgument, "Model::create: no context");
    std::shared_ptr<Model> m(new Model());
    m->context_ = context;
    m->config_ = ModelConfig::for_arch(weights.arch);
    const Arch arch = weights.arch;
    Builder b(*context, weights);
    m->feature_ = b.encoder("feature_encoder", arch, EncoderNorm::kInstance);
    m->context_enc_ = b.encoder("context_encoder", arch, EncoderNorm::kFoldedOrNone);

    const std::string me = "update_block.motion_encoder.";
    UpdateBlock& u = m->update_;
    u.corr_convs.push_back(b.conv(me + "convcorr1.0", 1, Activation::kRelu));
    if (arch == Arch::kLarge)
      u.corr_convs.push_back(b.conv(me + "convcorr2.0", 1, Activation::kRelu));
    u.flow_conv1 = b.conv(me + "convflow1.0", 1, Activation::kRelu);
    u.flow_conv2 = b.conv(me + "convflow2.0", 1, Activation::kRelu);
    u.motion_conv = b.conv(me + "conv.0", 1, Activation::kRelu);
    const int passes = arch == Arch::kLarge ? 2 : 1;
    for (int p = 1; p <= passes; ++p) {
      const std::string g = "update_block.recurrent_block.convgru" + std::to_string(p) + ".";
      u.gru.push_back({b.stacked(g + "convz", g + "convr", Activation::kSigmoid),
                       b.conv(g + "convq", 1, Activation::kTanh)});
    }
    u.flow_head1 = b.conv("update_block.flow_head.conv1", 1, Activation::kRelu);
    u.flow_head2 = b.conv("update_block.flow_head.conv2", 1, Activation::kNone);
    if (arch == Arch::kLarge) {
      m->mask_.conv1 = b.conv("mask_predictor.convrelu.0", 1, Activation::kRelu);
      m->mask_.conv2 = b.conv("mask_predictor.conv", 1, Activation::kNone, 0.25f);
    }
    return m;
  });
}

}  // namespace vkflow::raft
