#include "raft/encoder.hpp"

namespace vkflow::raft {
namespace {

// conv, then (instance norm + optional ReLU) when the encoder normalises that way.
DeviceTensor& conv_norm(Recorder& rec, const Encoder& e, const DeviceConv& conv,
                        const DeviceTensor& x, const std::string& name, bool relu) {
  const int oh = conv_out_size(x.h, conv.kh, conv.stride, conv.pad_y);
  const int ow = conv_out_size(x.w, conv.kw, conv.stride, conv.pad_x);
  DeviceTensor& y = rec.tensor(name, x.n, conv.out_c, oh, ow);
  conv2d(rec.ctx, rec.seq, conv, {all_of(x)}, all_of(y));
  if (e.norm == EncoderNorm::kInstance) instance_norm(rec.ctx, rec.seq, y, relu);
  return y;
}

// Temporaries are named by role and shape, not by block, so the blocks of a stage share them
// (the sequence orders the reuse with barriers); block outputs alternate between two buffers
// because each block reads the previous one's.
std::string role(const std::string& prefix, const std::string& what, int c, int h, int w) {
  return prefix + "." + what + "@" + std::to_string(c) + "x" + std::to_string(h) + "x" +
         std::to_string(w);
}

}  // namespace

DeviceTensor& record_encoder(Recorder& rec, const Encoder& e, const DeviceTensor& image,
                             const std::string& prefix, const std::string& output) {
  const DeviceTensor* x = &conv_norm(rec, e, e.stem, image, prefix + ".stem", true);
  for (size_t b = 0; b < e.blocks.size(); ++b) {
    const ResidualBlock& block = e.blocks[b];
    const DeviceTensor* y = x;
    for (size_t c = 0; c < block.convs.size(); ++c) {
      const DeviceConv& conv = block.convs[c];
      const int oh = conv_out_size(y->h, conv.kh, conv.stride, conv.pad_y);
      const int ow = conv_out_size(y->w, conv.kw, conv.stride, conv.pad_x);
      y = &conv_norm(rec, e, conv, *y, role(prefix, "conv" + std::to_string(c), conv.out_c, oh, ow),
                     true);
    }
    const DeviceTensor* skip = x;
    if (block.has_skip)
      skip = &conv_norm(rec, e, block.skip, *x, role(prefix, "skip", y->c, y->h, y->w), false);
    DeviceTensor& out = rec.tensor(role(prefix, "out" + std::to_string(b % 2), y->c, y->h, y->w),
                                   y->n, y->c, y->h, y->w);
    add_relu(rec.ctx, rec.seq, *skip, *y, out);
    x = &out;
  }
  DeviceTensor& out = rec.tensor(output, x->n, e.output.out_c, x->h, x->w);
  conv2d(rec.ctx, rec.seq, e.output, {all_of(*x)}, all_of(out));
  return out;
}

}  // namespace vkflow::raft
