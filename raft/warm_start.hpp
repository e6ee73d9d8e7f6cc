// RAFT's video warm start: the previous frame's low-resolution flow, carried forward to the
// next frame. Each pixel x moves to x + f(x); the next frame's flow at pixel p is the flow of
// the moved point nearest to p (what the RAFT authors do with scipy's griddata 'nearest').
#pragma once

#include <cstdint>
#include <span>
#include <vector>

namespace vkflow::raft {

class Estimator;
enum class Pass;

// Forward splatting with a reusable bucket grid: after the first call of a size it allocates
// nothing. Points are the moved pixels strictly inside (0, width) × (0, height), as in the
// authors' code; among equally near points the one from the lowest pixel index wins. With no
// point inside, the result is zero flow.
class ForwardSplat {
 public:
  // `flow` and `out`: interleaved (u, v), height × width, row-major; they must not overlap.
  // Each pixel x moves to x + direction·f(x) and carries f(x): +1 carries a forward flow to
  // the next frame; -1 a backward flow (frame t+1 to t) to frame t+2, whose backward flow at
  // a point is, at constant velocity, the one of the point it came from.
  void run(std::span<const float> flow, int width, int height, std::span<float> out,
           float direction = 1.f);

 private:
  std::vector<double> point_x_, point_y_;  // moved positions, grouped by cell
  std::vector<float> point_u_, point_v_;
  std::vector<uint32_t> point_index_;  // source pixel, for the tie rule
  std::vector<uint32_t> cell_start_;   // cells + 1 offsets into the grouped arrays
  std::vector<uint32_t> cell_fill_;
};

// The warm-start state of one stream (one estimator): whether the estimator's last flow may
// start the next frame, and the buffers that carry it forward. The flow stays on the device
// until a warm-started frame asks for it, so a stream without warm start downloads nothing.
class WarmStart {
 public:
  // Which of the estimator's flows it carries: the forward one, or a bidirectional call's
  // backward flow (splatted with direction -1).
  explicit WarmStart(Pass pass);

  // The start flow for the next frame of `estimator` at this input size (interleaved (u, v)
  // on the 1/8 grid): its last flow splatted forward. Empty, a cold start, on the first frame,
  // after reset(), after a failed frame or when the 1/8 grid changed. Valid until the next call.
  std::span<const float> next_start(Estimator& estimator, int width, int height);
  // A frame succeeded: its flow may start the next one.
  void frame_done() { has_previous_ = true; }
  // The next frame starts cold.
  void reset() { has_previous_ = false; }

 private:
  Pass pass_;
  ForwardSplat splat_;
  std::vector<float> previous_, start_;
  bool has_previous_ = false;
};

}  // namespace vkflow::raft
