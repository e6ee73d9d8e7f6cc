#include "raft/encoder.hpp"

#include <set>
#include <string>

namespace vkflow::raft {
namespace {

// Temporaries live in buffers named by slot and shape, not by block: a slot is taken for a
// tensor's lifetime and then free for the next tensor of that shape (the sequence orders the
// reuse with barriers). A residual stage then needs three buffers (the block input, the first
// conv's output, the second's; the sum goes where the first conv's output was), and every run
// with the same prefix shares them.
class Slots {
 public:
  Slots(Recorder& rec, std::string prefix, bool half)
      : rec_(rec), prefix_(std::move(prefix)), half_(half) {}
  std::string take(int c, int h, int w) {
    // Appended piece by piece: gcc 12 warns falsely (-Wrestrict) on "literal" + std::string.
    std::string shape(1, '@');
    shape.append(std::to_string(c)).append(1, 'x').append(std::to_string(h));
    shape.append(1, 'x').append(std::to_string(w));
    for (int k = 0;; ++k) {
      std::string name = prefix_;
      name.append(".t").append(std::to_string(k)).append(shape);
      if (live_.insert(name).second) return name;
    }
  }
  DeviceTensor& tensor(const std::string& name, int n, int c, int h, int w) {
    const bool half = half_ && uint64_t(n) * c * h * w <= rec_.ctx.info().max_texel_buffer_elements;
    return rec_.tensor(name, n, c, h, w, rt::MemoryKind::kDevice, half);
  }
  // Its buffer carries the slot's name.
  void release(const DeviceTensor* t) { live_.erase(t->buffer.name()); }

 private:
  Recorder& rec_;
  std::string prefix_;
  bool half_;
  std::set<std::string> live_;
};

// conv (+ norm, unless the caller normalises later) of x into a slot of the output's shape.
DeviceTensor& conv_norm(Recorder& rec, Slots& slots, const Encoder& e, const DeviceConv& conv,
                        const DeviceTensor& x, bool relu, bool normalize = true) {
  const int oh = conv_out_size(x.h, conv.kh, conv.stride, conv.pad_y);
  const int ow = conv_out_size(x.w, conv.kw, conv.stride, conv.pad_x);
  DeviceTensor& y = slots.tensor(slots.take(conv.out_c, oh, ow), x.n, conv.out_c, oh, ow);
  conv2d(rec.ctx, rec.seq, conv, {all_of(x)}, all_of(y));
  if (normalize && e.norm == EncoderNorm::kInstance) instance_norm(rec.ctx, rec.seq, y, relu);
  return y;
}

}  // namespace

DeviceTensor& record_encoder(Recorder& rec, const Encoder& e, const DeviceTensor& image,
                             const std::string& prefix, const std::string& output, bool half) {
  Slots slots(rec, prefix, half);
  const DeviceTensor* x = &conv_norm(rec, slots, e, e.stem, image, true);
  // With instance norm, the last conv's norm also adds the skip and applies the block's ReLU,
  // in place: one pass over the block's output instead of two.
  // Without a norm after it, the last conv adds the skip and applies the block's ReLU as it
  // writes its output (conv2d's residual).
  const bool norm_end = e.norm == EncoderNorm::kInstance;
  for (const ResidualBlock& block : e.blocks) {
    const DeviceTensor* skip =
        block.has_skip ? &conv_norm(rec, slots, e, block.skip, *x, false) : x;
    DeviceTensor* y = nullptr;
    for (size_t i = 0; i < block.convs.size(); ++i) {
      const bool last = i + 1 == block.convs.size();
      const DeviceTensor& in = y ? *y : *x;
      DeviceTensor* next;
      if (last && !norm_end) {
        const DeviceConv& conv = block.convs[i];
        next = &slots.tensor(slots.take(conv.out_c, skip->h, skip->w), in.n, conv.out_c, skip->h,
                             skip->w);
        conv2d(rec.ctx, rec.seq, conv, {all_of(in)}, all_of(*next), skip);
      } else {
        next = &conv_norm(rec, slots, e, block.convs[i], in, true, !last);
      }
      if (y) slots.release(y);
      y = next;
    }
    if (norm_end) instance_norm(rec.ctx, rec.seq, *y, true, kInstanceNormEps, skip);
    slots.release(x);
    if (skip != x) slots.release(skip);
    x = y;
  }
  DeviceTensor& out = rec.tensor(output, x->n, e.output.out_c, x->h, x->w);
  conv2d(rec.ctx, rec.seq, e.output, {all_of(*x)}, all_of(out));
  return out;
}

}  // namespace vkflow::raft
