#include "raft/update_block.hpp"

namespace vkflow::raft {

UpdateBlockRecorder::UpdateBlockRecorder(Recorder& rec, const UpdateBlock& block,
                                         const ModelConfig& config)
    : rec_(rec),
      block_(block),
      motion_dim_(config.motion_dim()),
      hidden_elements_(size_t(config.hidden_dim) * rec.ws.plane8()),
      motion_(rec.tensor("motion", 1, motion_dim_, rec.ws.h8, rec.ws.w8)),
      flow_features1_(rec.tensor("motion.flow1", 1, block.flow_conv1.out_c, rec.ws.h8, rec.ws.w8)),
      flow_features2_(rec.tensor("motion.flow2", 1, block.flow_conv2.out_c, rec.ws.h8, rec.ws.w8)),
      zr_(rec.tensor("gru.zr", 1, 2 * config.hidden_dim, rec.ws.h8, rec.ws.w8)),
      head_(rec.tensor("flow_head", 1, block.flow_head1.out_c, rec.ws.h8, rec.ws.w8)),
      delta_(rec.tensor("delta", 1, 2, rec.ws.h8, rec.ws.w8)) {
  for (size_t i = 0; i < block.corr_convs.size(); ++i)
    corr_features_.push_back(&rec.tensor("motion.corr" + std::to_string(i), 1,
                                         block.corr_convs[i].out_c, rec.ws.h8, rec.ws.w8));
  plan_kept_inputs(config);
}

void UpdateBlockRecorder::plan_kept_inputs(const ModelConfig& config) {
  kept_.assign(block_.gru.size(), {});
  // z,r's concatenation [h, context, motion] falls on V's blocks only if h and the context
  // fill whole blocks.
  if (config.hidden_dim % 4 != 0 || config.context_dim % 4 != 0) return;
  hidden_blocks_ = config.hidden_dim / 4;
  context_blocks_ = config.context_dim / 4;
  motion_blocks_ = (motion_dim_ + 3) / 4;
  const int blocks = 2 * hidden_blocks_ + context_blocks_ + motion_blocks_;
  for (size_t i = 0; i < block_.gru.size(); ++i) {
    const auto& pass = block_.gru[i];
    if (pass.zr.tiling.algorithm != ConvAlgorithm::kWinograd || pass.q_kept.weights.size() == 0 ||
        pass.zr.input_blocks != blocks - hidden_blocks_ ||
        pass.q_kept.input_blocks != blocks - hidden_blocks_)
      continue;
    // V's size depends on the blocks only; either conv's products may not fit.
    const uint64_t bytes =
        winograd_input_bytes(rec_.ctx, pass.zr, 1, rec_.ws.h8, rec_.ws.w8, blocks);
    if (bytes == 0 ||
        winograd_input_bytes(rec_.ctx, pass.q_kept, 1, rec_.ws.h8, rec_.ws.w8, blocks) == 0)
      continue;
    const DeviceTensor& v = rec_.tensor("gru.winograd_input" + std::to_string(i), 1,
                                        static_cast<int>(bytes / sizeof(float)), 1, 1);
    kept_[i] = {pass.zr.kh,    pass.zr.kw, pass.zr.pad_y,
                pass.zr.pad_x, 1,          rec_.ws.h8,
                rec_.ws.w8,    blocks,     pass.zr.tiling.texel_loads,
                &v.buffer};
  }
}

ChannelSlice UpdateBlockRecorder::flow() const {
  return slice(motion_, motion_dim_ - 2, 2);
}

const DeviceTensor& UpdateBlockRecorder::record(DeviceTensor& hidden, const DeviceTensor& context,
                                                const DeviceTensor& corr) {
  motion_encoder(corr);
  gru(hidden, context);
  flow_head(hidden);
  return delta_;
}

// motion = [conv(concat(convs(corr), convs(flow))), flow]; the flow channels are already there.
void UpdateBlockRecorder::motion_encoder(const DeviceTensor& corr) {
  const DeviceTensor* c = &corr;
  for (size_t i = 0; i < block_.corr_convs.size(); ++i) {
    conv2d(rec_.ctx, rec_.seq, block_.corr_convs[i], {all_of(*c)}, all_of(*corr_features_[i]));
    c = corr_features_[i];
  }
  conv2d(rec_.ctx, rec_.seq, block_.flow_conv1, {flow()}, all_of(flow_features1_));
  conv2d(rec_.ctx, rec_.seq, block_.flow_conv2, {all_of(flow_features1_)}, all_of(flow_features2_));
  conv2d(rec_.ctx, rec_.seq, block_.motion_conv, {all_of(*c), all_of(flow_features2_)},
         slice(motion_, 0, motion_dim_ - 2));
}

// One pass (small: 3×3) or two (large: 1×5 then 5×1) of z, r = σ(conv([h, x])),
// q = tanh(conv([r h, x])), h = (1 - z) h + z q.
void UpdateBlockRecorder::gru(DeviceTensor& hidden, const DeviceTensor& context) {
  const size_t n = hidden_elements_;
  for (size_t i = 0; i < block_.gru.size(); ++i) {
    const auto& pass = block_.gru[i];
    if (const WinogradInput& v = kept_[i]; v.v) {
      const int context_at = hidden_blocks_, motion_at = context_at + context_blocks_,
                rh_at = motion_at + motion_blocks_;
      if (!context_kept_) winograd_transform(rec_.ctx, rec_.seq, v, context_at, {all_of(context)});
      winograd_transform(rec_.ctx, rec_.seq, v, 0, {all_of(hidden)});
      winograd_transform(rec_.ctx, rec_.seq, v, motion_at, {all_of(motion_)});
      winograd_conv_from(rec_.ctx, rec_.seq, pass.zr, v, 0, all_of(zr_));
      // r * h into V as it is transformed, and h's update in q's output stage.
      const ChannelSlice z = slice(zr_, 0, hidden.c), r = slice(zr_, hidden.c, hidden.c);
      winograd_transform_product(rec_.ctx, rec_.seq, v, rh_at, r, all_of(hidden));
      winograd_conv_from(rec_.ctx, rec_.seq, pass.q_kept, v, context_at, all_of(hidden), &z);
      continue;
    }
    // Off the kept path r * h and q are stored (allocated only when some pass needs them).
    DeviceTensor& rh = rec_.tensor("gru.rh", 1, hidden.c, hidden.h, hidden.w);
    DeviceTensor& q = rec_.tensor("gru.q", 1, hidden.c, hidden.h, hidden.w);
    conv2d(rec_.ctx, rec_.seq, pass.zr, {all_of(hidden), all_of(context), all_of(motion_)},
           all_of(zr_));
    multiply(rec_.ctx, rec_.seq, {&zr_, n}, {&hidden, 0}, {&rh, 0}, n);
    conv2d(rec_.ctx, rec_.seq, pass.q, {all_of(rh), all_of(context), all_of(motion_)}, all_of(q));
    gru_update(rec_.ctx, rec_.seq, {&zr_, 0}, {&q, 0}, {&hidden, 0}, n);
  }
  context_kept_ = true;
}

void UpdateBlockRecorder::flow_head(const DeviceTensor& hidden) {
  conv2d(rec_.ctx, rec_.seq, block_.flow_head1, {all_of(hidden)}, all_of(head_));
  conv2d(rec_.ctx, rec_.seq, block_.flow_head2, {all_of(head_)}, all_of(delta_));
}

}  // namespace vkflow::raft
