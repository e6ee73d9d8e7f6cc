// From the 1/8 flow to the padded input size: RAFT's convex upsampling, each full-resolution
// pixel a softmax-weighted combination of its 3×3 coarse neighbours with weights from the mask
// head on the final hidden state (RAFT), or bilinear ×8 (RAFT-small).
#pragma once

#include "raft/model.hpp"
#include "raft/workspace.hpp"

namespace vkflow::raft {

// flow_up (1×2×8H×8W) = upsample(flow_low (1×2×H×W)), both scaled ×8 as RAFT's are.
void record_upsampling(Recorder& rec, const Model& model, const DeviceTensor& hidden,
                       const DeviceTensor& flow_low, DeviceTensor& flow_up);

}  // namespace vkflow::raft
