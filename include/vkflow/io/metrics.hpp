// Flow accuracy against ground truth: EPE, n-pixel accuracies and KITTI Fl-all.
#pragma once

#include <cstddef>

#include "vkflow/io/flow_io.hpp"

namespace vkflow::io {

struct FlowMetrics {
  double epe = 0;                    // mean end-point error over valid GT pixels
  double px1 = 0, px3 = 0, px5 = 0;  // fraction of valid pixels with EPE < 1, 3, 5
  double fl_all = 0;                 // KITTI outlier fraction: EPE > 3 px and EPE > 5 % of |gt|
  size_t valid_pixels = 0;
};

// Only pixels valid in the ground truth count. The estimate's own validity is ignored:
// its values are scored as computed (a non-finite estimate counts as an infinite error).
// kInvalidArgument when the sizes differ, a field is inconsistent, or the ground truth has
// no valid pixel.
Result<FlowMetrics> evaluate_flow(const FlowField& estimate, const FlowField& ground_truth);

}  // namespace vkflow::io
