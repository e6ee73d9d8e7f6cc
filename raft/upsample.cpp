#include "raft/upsample.hpp"

namespace vkflow::raft {

void record_upsampling(Recorder& rec, const Model& model, const DeviceTensor& hidden,
                       const DeviceTensor& flow_low, DeviceTensor& flow_up) {
  if (!model.config().convex_upsampling) {
    bilinear_upsample8(rec.ctx, rec.seq, flow_low, flow_up);
    return;
  }
  // The mask never feeds back into the loop, so it is computed once, after the last iteration.
  const MaskHead& head = model.mask_head();
  DeviceTensor& hidden_mask = rec.tensor("mask.hidden", 1, head.conv1.out_c, hidden.h, hidden.w);
  DeviceTensor& mask = rec.tensor("mask", 1, head.conv2.out_c, hidden.h, hidden.w);
  conv2d(rec.ctx, rec.seq, head.conv1, {all_of(hidden)}, all_of(hidden_mask));
  conv2d(rec.ctx, rec.seq, head.conv2, {all_of(hidden_mask)}, all_of(mask));
  convex_upsample(rec.ctx, rec.seq, flow_low, mask, flow_up);
}

}  // namespace vkflow::raft
