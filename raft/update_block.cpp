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
      rh_(rec.tensor("gru.rh", 1, config.hidden_dim, rec.ws.h8, rec.ws.w8)),
      q_(rec.tensor("gru.q", 1, config.hidden_dim, rec.ws.h8, rec.ws.w8)),
      head_(rec.tensor("flow_head", 1, block.flow_head1.out_c, rec.ws.h8, rec.ws.w8)),
      delta_(rec.tensor("delta", 1, 2, rec.ws.h8, rec.ws.w8)) {
  for (size_t i = 0; i < block.corr_convs.size(); ++i)
    corr_features_.push_back(&rec.tensor("motion.corr" + std::to_string(i), 1,
                                         block.corr_convs[i].out_c, rec.ws.h8, rec.ws.w8));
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
  for (const auto& pass : block_.gru) {
    conv2d(rec_.ctx, rec_.seq, pass.zr, {all_of(hidden), all_of(context), all_of(motion_)},
           all_of(zr_));
    multiply(rec_.ctx, rec_.seq, {&zr_, n}, {&hidden, 0}, {&rh_, 0}, n);
    conv2d(rec_.ctx, rec_.seq, pass.q, {all_of(rh_), all_of(context), all_of(motion_)}, all_of(q_));
    gru_update(rec_.ctx, rec_.seq, {&zr_, 0}, {&q_, 0}, {&hidden, 0}, n);
  }
}

void UpdateBlockRecorder::flow_head(const DeviceTensor& hidden) {
  conv2d(rec_.ctx, rec_.seq, block_.flow_head1, {all_of(hidden)}, all_of(head_));
  conv2d(rec_.ctx, rec_.seq, block_.flow_head2, {all_of(head_)}, all_of(delta_));
}

}  // namespace vkflow::raft
