#include "vkflow/io/metrics.hpp"

#include <cmath>
#include <limits>
#include <string>

namespace vkflow::io {

Result<FlowMetrics> evaluate_flow(const FlowField& estimate, const FlowField& ground_truth) {
  if (!is_consistent(estimate) || !is_consistent(ground_truth)) {
    return Error{ErrorCode::kInvalidArgument, "evaluate_flow: inconsistent flow field"};
  }
  if (estimate.width != ground_truth.width || estimate.height != ground_truth.height) {
    return Error{ErrorCode::kInvalidArgument,
                 "evaluate_flow: estimate is " + std::to_string(estimate.width) + "x" +
                     std::to_string(estimate.height) + " but ground truth is " +
                     std::to_string(ground_truth.width) + "x" +
                     std::to_string(ground_truth.height)};
  }
  // KITTI thresholds: absolute 3 px and relative 5 % of the ground-truth magnitude.
  constexpr double kOutlierPixels = 3.0, kOutlierRelative = 0.05;
  double epe_sum = 0;
  size_t valid = 0, below1 = 0, below3 = 0, below5 = 0, outliers = 0;
  for (size_t i = 0; i < ground_truth.valid.size(); ++i) {
    if (!ground_truth.valid[i]) continue;
    const double gu = ground_truth.uv[2 * i], gv = ground_truth.uv[2 * i + 1];
    double epe = std::hypot(estimate.uv[2 * i] - gu, estimate.uv[2 * i + 1] - gv);
    if (!std::isfinite(epe)) epe = std::numeric_limits<double>::infinity();
    ++valid;
    epe_sum += epe;
    below1 += epe < 1.0;
    below3 += epe < 3.0;
    below5 += epe < 5.0;
    outliers += epe > kOutlierPixels && epe > kOutlierRelative * std::hypot(gu, gv);
  }
  if (valid == 0) {
    return Error{ErrorCode::kInvalidArgument, "evaluate_flow: ground truth has no valid pixel"};
  }
  const double n = static_cast<double>(valid);
  FlowMetrics metrics;
  metrics.epe = epe_sum / n;
  metrics.px1 = static_cast<double>(below1) / n;
  metrics.px3 = static_cast<double>(below3) / n;
  metrics.px5 = static_cast<double>(below5) / n;
  metrics.fl_all = static_cast<double>(outliers) / n;
  metrics.valid_pixels = valid;
  return metrics;
}

}  // namespace vkflow::io
