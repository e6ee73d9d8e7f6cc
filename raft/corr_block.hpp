// RAFT's correlation block: the pyramid built once per frame from fmap1 and fmap2, then one
// lookup per iteration around the current coordinates. Both of RAFT's variants sit behind it:
// the all-pairs volume (CorrBlock) and the on-the-fly lookup (AlternateCorrBlock).
#pragma once

#include <array>
#include <cstdint>

#include "raft/ops.hpp"
#include "vkflow/types.hpp"

namespace vkflow::raft {

struct Recorder;

class CorrBlock {
 public:
  // Bytes of the level-0 volume on a 1/8 grid: one value per pair of pixels, 2 bytes with
  // half_volume, else 4.
  static uint64_t volume_bytes(int h8, int w8, bool half = false);
  // Whether Precision `precision` keeps this volume as 16-bit floats (a texel volume only).
  static bool half_volume(const rt::DeviceInfo& info, int h8, int w8, int feature_dim,
                          Precision precision);
  // Whether the volume is built from channel blocks and read through texel buffers (then it
  // may exceed the storage binding limit), and whether the device can hold it either way.
  static bool texel_volume(const rt::DeviceInfo& info, int h8, int w8, int feature_dim);
  static bool volume_fits(const rt::DeviceInfo& info, int h8, int w8, int feature_dim);

  // Records the pyramid of `levels` levels: kVolume correlates fmap1 with fmap2 and pools the
  // volume; kOnTheFly pools fmap2 only, and each lookup computes the dot products it samples
  // (memory linear in the pixel count instead of quadratic).
  CorrBlock(Recorder& rec, CorrelationMode mode, Precision precision, const DeviceTensor& fmap1,
            const DeviceTensor& fmap2, int levels, int radius);

  // Records the correlation features at `coords` (1×2×H×W) into `out`: every level sampled on
  // a (2 radius + 1)² window, levels × (2 radius + 1)² channels.
  void lookup(const DeviceTensor& coords, const ChannelSlice& out) const;

 private:
  Recorder& rec_;
  CorrelationMode mode_;
  const DeviceTensor& fmap1_;
  std::array<const DeviceTensor*, 4> pyramid_{};  // kOnTheFly with texel_: channel blocks
  int radius_;
  bool texel_ = false;  // the levels (or channel blocks) are read through texel buffers
  const DeviceTensor* fmap1_blocks_ = nullptr;
};

}  // namespace vkflow::raft
