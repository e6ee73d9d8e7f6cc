#include "raft/corr_block.hpp"

#include "raft/workspace.hpp"

namespace vkflow::raft {

uint64_t CorrBlock::volume_bytes(int h8, int w8, bool half) {
  const uint64_t pixels = uint64_t(h8) * w8;
  return pixels * pixels * (half ? 2 : 4);
}

bool CorrBlock::half_volume(const rt::DeviceInfo& info, int h8, int w8, int feature_dim,
                            Precision precision) {
  return precision == Precision::kFp16 && info.storage_16bit &&
         texel_volume(info, h8, w8, feature_dim);
}

bool CorrBlock::texel_volume(const rt::DeviceInfo& info, int h8, int w8, int feature_dim) {
  const uint64_t pixels = uint64_t(h8) * w8;
  return feature_dim % 4 == 0 && pixels * pixels <= info.max_texel_buffer_elements &&
         pixels * feature_dim / 4 <= info.max_texel_buffer_elements;
}

bool CorrBlock::volume_fits(const rt::DeviceInfo& info, int h8, int w8, int feature_dim) {
  return volume_bytes(h8, w8) <= info.max_storage_buffer_range ||
         texel_volume(info, h8, w8, feature_dim);
}

CorrBlock::CorrBlock(Recorder& rec, CorrelationMode mode, Precision precision,
                     const DeviceTensor& fmap1, const DeviceTensor& fmap2, int levels, int radius)
    : rec_(rec), mode_(mode), fmap1_(fmap1), radius_(radius) {
  if (levels < 1 || levels > int(pyramid_.size()))
    fail(ErrorCode::kInternal, "the correlation pyramid has 1 to 4 levels");
  const int h8 = fmap1.h, w8 = fmap1.w;
  const int pairs = h8 * w8;  // volume planes: one per pixel of fmap1
  // Channel blocks of a feature map, for the kernels that read 4 channels per texel (the maps
  // keep their NCHW copies: the backward pass reads them).
  auto pack = [&](const DeviceTensor& t, const std::string& role) {
    DeviceTensor& blocks = rec.tensor(role + ".blocks", t.n, t.c, t.h, t.w);
    pack_channel_blocks(rec.ctx, rec.seq, t, blocks);
    return &blocks;
  };
  // `first` and its 2x2 average pools down to `levels` levels, as tensors called name + l.
  auto pool_chain = [&](const DeviceTensor& first, const std::string& name, rt::MemoryKind kind,
                        bool half) {
    std::array<const DeviceTensor*, 4> chain{&first};
    for (int l = 1; l < levels; ++l) {
      const DeviceTensor& above = *chain[l - 1];
      DeviceTensor& next = rec.tensor(name + std::to_string(l), above.n, above.c, above.h / 2,
                                      above.w / 2, kind, half);
      avg_pool2x2(rec.ctx, rec.seq, above, next);
      chain[l] = &next;
    }
    return chain;
  };
  if (mode == CorrelationMode::kVolume) {
    texel_ = texel_volume(rec.ctx.info(), h8, w8, fmap1.c);
    const bool half = half_volume(rec.ctx.info(), h8, w8, fmap1.c, precision);
    if (!texel_) {
      // A volume within one storage binding, pooled level by level as RAFT does.
      DeviceTensor& level0 = rec.tensor("corr0", pairs, 1, h8, w8);
      correlation_volume(rec.ctx, rec.seq, fmap1, fmap2, level0);
      pyramid_ = pool_chain(level0, "corr", rt::MemoryKind::kDevice, half);
      return;
    }
    // Each level as the product of channel blocks, read back through texel buffers where the
    // device's texel limit allows (then at any size past the storage binding, written in ranges
    // of planes). Pooling commutes with the product, so level l is the product with fmap2
    // pooled l times: a quarter of the work per level, and no pass over the volume.
    const DeviceTensor* f1 = pack(fmap1, "corr.fmap1");
    const auto maps = pool_chain(fmap2, "fmap2_", rt::MemoryKind::kDevice, false);
    // vec4 stores only where every level's planes allow them: one product pipeline to compile,
    // not two (a cold first run of the example pair, whose level 3 has 35 pixels, took 0.4 s
    // longer with both).
    CorrTiling tiling = default_corr_tiling(rec.ctx.info());
    for (int l = 0; l < levels; ++l) tiling.vec4_stores &= maps[l]->plane() % 4 == 0;
    for (int l = 0; l < levels; ++l) {
      const std::string name = std::to_string(l);
      DeviceTensor& level = rec.tensor("corr" + name, pairs, 1, maps[l]->h, maps[l]->w,
                                       rt::MemoryKind::kDeviceRanged, half);
      correlation_volume(rec.ctx, rec.seq, *f1, *pack(*maps[l], "corr.fmap2_" + name), level, true,
                         0, &tiling);
      pyramid_[l] = &level;
    }
    return;
  }
  pyramid_ = pool_chain(fmap2, "fmap2_", rt::MemoryKind::kDevice, false);
  // The lookup reads 4 channels per load from channel blocks, where the device's texel
  // buffers hold them.
  texel_ = fmap1.c % 4 == 0 && fmap1.elements() / 4 <= rec.ctx.info().max_texel_buffer_elements;
  if (texel_) {
    fmap1_blocks_ = pack(fmap1, "corr.fmap1");
    for (int l = 0; l < levels; ++l)
      pyramid_[l] = pack(*pyramid_[l], "corr.fmap2_" + std::to_string(l));
  }
}

void CorrBlock::lookup(const DeviceTensor& coords, const ChannelSlice& out) const {
  if (mode_ == CorrelationMode::kVolume)
    corr_lookup_volume(rec_.ctx, rec_.seq, pyramid_, coords, radius_, out, texel_);
  else
    corr_lookup_on_the_fly(rec_.ctx, rec_.seq, texel_ ? *fmap1_blocks_ : fmap1_, pyramid_, coords,
                           radius_, out, texel_);
}

}  // namespace vkflow::raft
