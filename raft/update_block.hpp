// RAFT's update block (BasicUpdateBlock / SmallUpdateBlock), recorded once per iteration: the
// motion encoder over the correlation features and the current flow, the ConvGRU over
// x = [context, motion] and the flow head that predicts the flow update.
#pragma once

#include "raft/model.hpp"
#include "raft/workspace.hpp"

namespace vkflow::raft {

class UpdateBlockRecorder {
 public:
  // Makes the block's tensors on the workspace's 1/8 grid.
  UpdateBlockRecorder(Recorder& rec, const UpdateBlock& block, const ModelConfig& config);

  // The current flow (coords1 - coords0): the last two channels of the motion features, where
  // the motion encoder's output concatenation wants it. The coordinate update writes it.
  ChannelSlice flow() const;

  // One iteration: hidden = GRU(hidden, [context, motion_encoder(corr, flow)]); returns the
  // flow head's delta on hidden (1×2×H×W).
  const DeviceTensor& record(DeviceTensor& hidden, const DeviceTensor& context,
                             const DeviceTensor& corr);

 private:
  void motion_encoder(const DeviceTensor& corr);
  void gru(DeviceTensor& hidden, const DeviceTensor& context);
  // Whether pass i keeps its Winograd input (kept_[i].v set), and its blocks.
  void plan_kept_inputs(const ModelConfig& config);
  void flow_head(const DeviceTensor& hidden);

  Recorder& rec_;
  const UpdateBlock& block_;
  int motion_dim_;
  size_t hidden_elements_;
  DeviceTensor& motion_;
  std::vector<DeviceTensor*> corr_features_;  // one per conv over the correlation features
  DeviceTensor &flow_features1_, &flow_features2_;
  DeviceTensor& zr_;  // GRU: z and r in one tensor (r * h and q only off the kept path)
  DeviceTensor &head_, &delta_;
  // Per GRU pass, when its convs run as Winograd and V fits: V's blocks are
  // [h | context | motion | r·h], so z,r read the first three and q (q_kept) the last three;
  // the context is transformed once per recording, the rest once per iteration.
  std::vector<WinogradInput> kept_;
  int hidden_blocks_ = 0, context_blocks_ = 0, motion_blocks_ = 0;
  bool context_kept_ = false;
};

}  // namespace vkflow::raft
