// RAFT inference for one stream of image pairs: owns the per-size device buffers and the
// recorded command sequence, and reuses both for every following frame of the same size.
#pragma once

#include <map>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "raft/model.hpp"
#include "runtime/sequence.hpp"

namespace vkflow::raft {

enum class CorrMode { kAuto, kVolume, kOnTheFly };
enum class PadMode { kCentered, kKittiBottom };
const char* to_string(CorrMode mode);

struct EstimateOptions {
  int iterations = 12;
  CorrMode corr = CorrMode::kAuto;
  PadMode pad = PadMode::kCentered;
  bool full_resolution = true;  // false: skip the upsampling, return the 1/8 flow only
  // Warm start: the low-resolution flow (interleaved u, v on the padded 1/8 grid), or empty.
  std::span<const float> flow_init;
};

// An interleaved 8-bit RGB or BGR image in host memory.
struct HostImage {
  const uint8_t* data = nullptr;
  int width = 0, height = 0;
  size_t row_stride = 0;  // bytes; 0 = width * 3
  bool bgr = false;
};

struct FlowResult {
  int width = 0, height = 0;      // the input size
  std::vector<float> flow;        // interleaved u, v, height × width (empty if !full_resolution)
  int low_width = 0, low_height = 0;
  std::vector<float> flow_low;    // interleaved u, v on the padded 1/8 grid
  CorrMode corr_used = CorrMode::kVolume;
  std::vector<rt::StageTiming> timings;  // GPU milliseconds per stage
};

// Padding to a multiple of 8 by edge replication: centred (extra row/column at the
// bottom/right) or, for KITTI, all rows at the bottom.
Pad padding_for(int height, int width, PadMode mode);

// Smallest input RAFT accepts: smaller images make a 1-pixel pyramid level.
constexpr int kMinInputSide = 128;

class Estimator {
 public:
  explicit Estimator(std::shared_ptr<const Model> model);
  ~Estimator();
  Estimator(const Estimator&) = delete;
  Estimator& operator=(const Estimator&) = delete;

  Result<FlowResult> estimate(const HostImage& image1, const HostImage& image2,
                              const EstimateOptions& options = {});

  // Which correlation mode `auto` picks for an input size on this device.
  CorrMode resolve_corr_mode(int height, int width, CorrMode requested) const;
  const Model& model() const { return *model_; }

 private:
  struct Workspace;
  void prepare(int height, int width, const EstimateOptions& options, CorrMode mode);
  void record(const EstimateOptions& options, CorrMode mode);

  std::shared_ptr<const Model> model_;
  std::unique_ptr<Workspace> ws_;
};

}  // namespace vkflow::raft
