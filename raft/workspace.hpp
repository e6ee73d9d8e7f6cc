// The per-size state of one estimator: the buffers the host writes and reads every frame
// (host links), the tensors of the recorded forward pass, and the sequence they are recorded
// in. A new input size, padding or correlation mode makes a new workspace.
#pragma once

#include <map>
#include <memory>
#include <set>
#include <string>

#include "raft/corr_block.hpp"
#include "raft/ops.hpp"
#include "runtime/sequence.hpp"
#include "runtime/transfer.hpp"

namespace vkflow::raft {

// A device tensor the host fills or reads every frame. On unified memory the device buffer is
// mapped; otherwise a staging buffer is copied inside the recorded sequence (or, for a result
// the sequence does not copy out, by a CopyBatch when the host asks for it).
struct HostLink {
  DeviceTensor device;
  rt::Buffer staging;

  static HostLink create(rt::Context& ctx, int n, int c, int h, int w, const std::string& name);
  void* host() const { return device.buffer.mapped() ? device.buffer.mapped() : staging.mapped(); }
  // Staging -> device and device -> staging, recorded into a sequence (nothing when mapped).
  void record_copy_in(rt::Sequence& seq) const;
  void record_copy_out(rt::Sequence& seq) const;
  // Device -> staging now, outside the sequence (nothing when mapped).
  void read_back(rt::CopyBatch& batch) const;
};

struct Workspace {
  int height = 0, width = 0;  // input size
  Pad pad;
  int padded_h = 0, padded_w = 0, h8 = 0, w8 = 0;
  CorrelationMode mode = CorrelationMode::kVolume;

  // The raw images in their PixelFormat (rows tightly packed, padded to a whole number of
  // 32-bit words), image_capacity bytes each.
  HostLink image_bytes[2];
  size_t image_capacity = 0;
  // Coords1 and flow at the start of the loop (zero or warm start), written by the host.
  HostLink init_coords, init_flow;
  // The results: the 1/8 flow and the upsampled flow on the padded grid, planar (u, v).
  HostLink flow_low, flow_up;
  // Counts of NaN and infinite values in the results (uint32: forward, backward), zeroed by the
  // host before each submission.
  HostLink non_finite;

  // The backward flow (image 2 to image 1) and the forward-backward consistency mask (input
  // size, 1 = consistent), made by the first bidirectional call.
  struct Backward {
    HostLink init_coords, init_flow;  // its start state (zero or warm start)
    HostLink flow_low, flow_up, consistency;
  };
  std::unique_ptr<Backward> backward;

  std::map<std::string, DeviceTensor> tensors;  // the forward pass's, by name
  std::unique_ptr<rt::Sequence> sequence;
  // The tensors asked for since begin_recording: one of them the recorded commands already use.
  std::set<std::string> recorded;

  static std::unique_ptr<Workspace> create(rt::Context& ctx, int height, int width, Pad pad,
                                           CorrelationMode mode, size_t image_bytes);
  size_t plane8() const { return size_t(h8) * w8; }
  Backward& backward_links(rt::Context& ctx);
  // The tensor called `name`, made (or remade, if its shape changed) on first use, so a
  // re-recording with other options reuses every buffer it can. Within one recording a name
  // keeps its shape: a remade buffer would be freed under commands already recorded, so that
  // is an internal error.
  DeviceTensor& tensor(rt::Context& ctx, const std::string& name, int n, int c, int h, int w,
                       rt::MemoryKind kind = rt::MemoryKind::kDevice, bool half = false);
  void begin_recording() { recorded.clear(); }
};

// What every module's recorder works with: the device, the sequence being recorded and the
// workspace that holds the tensors.
struct Recorder {
  rt::Context& ctx;
  rt::Sequence& seq;
  Workspace& ws;
  DeviceTensor& tensor(const std::string& name, int n, int c, int h, int w,
                       rt::MemoryKind kind = rt::MemoryKind::kDevice, bool half = false) {
    return ws.tensor(ctx, name, n, c, h, w, kind, half);
  }
};

}  // namespace vkflow::raft
