#include "raft/warm_start.hpp"

#include <algorithm>
#include <cmath>

#include "raft/estimator.hpp"
#include "runtime/error.hpp"

namespace vkflow::raft {

void ForwardSplat::run(std::span<const float> flow, int width, int height, std::span<float> out,
                       float direction) {
  if (width <= 0 || height <= 0) fail(ErrorCode::kInvalidArgument, "warm start: empty flow");
  const size_t pixels = size_t(width) * height;
  if (flow.size() != 2 * pixels || out.size() != 2 * pixels)
    fail(ErrorCode::kInvalidArgument, "warm start: flow and output must hold 2 x width x height");

  // Bucket the moved points into a grid of 1×1 cells (counting sort; cell of (x, y) is
  // (floor x, floor y)). resize() keeps capacity, so same-size calls allocate nothing.
  const size_t cells = pixels;
  cell_start_.assign(cells + 1, 0);
  auto cell_of = [&](size_t p, double& x, double& y) -> int64_t {
    x = double(p % width) + double(direction) * double(flow[2 * p]);
    y = double(p / width) + double(direction) * double(flow[2 * p + 1]);
    // Strict bounds as in the authors' forward_interpolate; NaN fails both tests.
    if (!(x > 0 && x < width && y > 0 && y < height)) return -1;
    return int64_t(y) * width + int64_t(x);
  };
  size_t inside = 0;
  for (size_t p = 0; p < pixels; ++p) {
    double x, y;
    const int64_t c = cell_of(p, x, y);
    if (c >= 0) {
      cell_start_[size_t(c) + 1]++;
      ++inside;
    }
  }
  if (inside == 0) {
    std::fill(out.begin(), out.end(), 0.f);
    return;
  }
  for (size_t c = 0; c < cells; ++c) cell_start_[c + 1] += cell_start_[c];
  cell_fill_.assign(cell_start_.begin(), cell_start_.end() - 1);
  point_x_.resize(inside);
  point_y_.resize(inside);
  point_u_.resize(inside);
  point_v_.resize(inside);
  point_index_.resize(inside);
  for (size_t p = 0; p < pixels; ++p) {
    double x, y;
    const int64_t c = cell_of(p, x, y);
    if (c < 0) continue;
    const uint32_t slot = cell_fill_[size_t(c)]++;
    point_x_[slot] = x;
    point_y_[slot] = y;
    point_u_[slot] = flow[2 * p];
    point_v_[slot] = flow[2 * p + 1];
    point_index_[slot] = uint32_t(p);
  }

  // For each pixel, search rings of cells around it until no closer point can exist. The query
  // (X, Y) is the corner of cell (X, Y); a cell on ring r is at least r - 1 away.
  for (int qy = 0; qy < height; ++qy)
    for (int qx = 0; qx < width; ++qx) {
      double best = INFINITY;
      uint32_t best_slot = 0, best_index = UINT32_MAX;
      auto visit = [&](int cx, int cy) {
        const size_t c = size_t(cy) * width + cx;
        for (uint32_t s = cell_start_[c]; s < cell_start_[c + 1]; ++s) {
          const double dx = point_x_[s] - qx, dy = point_y_[s] - qy;
          const double d2 = dx * dx + dy * dy;
          if (d2 < best || (d2 == best && point_index_[s] < best_index)) {
            best = d2;
            best_slot = s;
            best_index = point_index_[s];
          }
        }
      };
      const int max_ring = std::max({qx, width - 1 - qx, qy, height - 1 - qy});
      for (int r = 0; r <= max_ring; ++r) {
        // Equal distances keep searching: a farther ring may hold a tie with a lower index.
        if (best_index != UINT32_MAX && double(r - 1) * double(r - 1) > best) break;
        const int x0 = std::max(qx - r, 0), x1 = std::min(qx + r, width - 1);
        if (qy - r >= 0)
          for (int cx = x0; cx <= x1; ++cx) visit(cx, qy - r);
        if (r > 0 && qy + r < height)
          for (int cx = x0; cx <= x1; ++cx) visit(cx, qy + r);
        const int y0 = std::max(qy - r + 1, 0), y1 = std::min(qy + r - 1, height - 1);
        for (int cy = y0; cy <= y1 && r > 0; ++cy) {
          if (qx - r >= 0) visit(qx - r, cy);
          if (qx + r < width) visit(qx + r, cy);
        }
      }
      const size_t q = size_t(qy) * width + qx;
      out[2 * q] = point_u_[best_slot];
      out[2 * q + 1] = point_v_[best_slot];
    }
}

WarmStart::WarmStart(Pass pass) : pass_(pass) {}

std::span<const float> WarmStart::next_start(Estimator& estimator, int width, int height) {
  if (!has_previous_) return {};
  const auto low = Estimator::low_size(width, height);
  if (estimator.flow_low_size(pass_) != low) return {};
  const size_t values = size_t(2) * low.first * low.second;
  previous_.resize(values);  // keeps its capacity: same-size frames allocate nothing
  start_.resize(values);
  unwrap(estimator.copy_flow_low(previous_, pass_));
  splat_.run(previous_, low.first, low.second, start_, pass_ == Pass::kBackward ? -1.f : 1.f);
  return start_;
}

}  // namespace vkflow::raft
