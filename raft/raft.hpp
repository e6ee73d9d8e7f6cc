// RAFT's forward pass (Teed & Deng, ECCV 2020), recorded once per size and options: encoders,
// context split, correlation pyramid, the recurrent updates, upsampling. Each module is
// recorded by its own file: encoder, corr_block, update_block, upsample.
#pragma once

#include <array>

#include "raft/corr_block.hpp"
#include "raft/model.hpp"
#include "raft/workspace.hpp"

namespace vkflow::raft {

struct ForwardSettings {
  int iterations = 12;
  CorrelationMode corr = CorrelationMode::kVolume;  // resolved: kVolume or kOnTheFly
  bool upsample = true;                             // false: stop at the 1/8 flow
  // The byte layouts of image 1 / 2 (packed rows), converted to RGB while normalising.
  std::array<PixelFormat, 2> format{PixelFormat::kRgb8, PixelFormat::kRgb8};
  // Also the backward flow (image 2 to image 1) into ws.backward, and, with upsampling, the
  // forward-backward consistency mask. The backward pass reuses both feature maps and starts
  // cold from init_coords / init_flow, so these must hold the zero flow.
  bool backward = false;
  float consistency_alpha = 0.01f, consistency_beta = 0.5f;
};

// Records the forward pass into rec.seq. Reads the workspace's image bytes and start state
// (init_coords, init_flow) and writes its flow_low and, when upsampling, flow_up (and, with
// settings.backward, the same of ws.backward plus its consistency mask).
void record_forward(Recorder& rec, const Model& model, const ForwardSettings& settings);

}  // namespace vkflow::raft
