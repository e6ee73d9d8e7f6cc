// The scalar reference: one plain-loop function per RAFT operator, no Vulkan, NCHW float32.
// It is the oracle the shader tests compare against, so clarity beats speed here.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace vkflow::reference {

struct Tensor {
  int n = 0, c = 0, h = 0, w = 0;
  std::vector<float> data;  // n*c*h*w, NCHW

  Tensor() = default;
  Tensor(int n_, int c_, int h_, int w_, float fill = 0.f);
  size_t size() const { return data.size(); }
  float& at(int in, int ic, int y, int x);
  float at(int in, int ic, int y, int x) const;
};

enum class Activation { kNone, kRelu, kSigmoid, kTanh };

struct Conv2dParams {
  int stride = 1;
  int pad_y = 0, pad_x = 0;  // zero padding, per axis
  Activation activation = Activation::kNone;
};

// Convolution of the channel-concatenation of `inputs` (all with the same n, h, w).
// weight: out_c × (Σ input channels) × kh × kw (OIHW); bias: out_c values or empty (zero).
Tensor conv2d(const std::vector<const Tensor*>& inputs, const std::vector<float>& weight,
              const std::vector<float>& bias, int out_c, int kh, int kw, const Conv2dParams& p);

// Per (image, channel) over H×W, biased variance, no affine; optional ReLU afterwards.
Tensor instance_norm(const Tensor& x, bool relu, float eps = 1e-5f);

// Eval-mode batch norm: gamma * (x - mean) / sqrt(var + eps) + beta, per channel.
Tensor batch_norm(const Tensor& x, const std::vector<float>& gamma, const std::vector<float>& beta,
                  const std::vector<float>& mean, const std::vector<float>& var, float eps = 1e-5f);

Tensor add_relu(const Tensor& a, const Tensor& b);  // relu(a + b)
Tensor multiply(const Tensor& a, const Tensor& b);  // a * b, elementwise

// All-pairs correlation of two 1×C×H×W maps: out has n = H*W planes (one per pixel p of f1,
// row-major p = y*W + x), c = 1, and H×W entries <f1(p), f2(q)> / sqrt(C).
Tensor correlation_volume(const Tensor& f1, const Tensor& f2);

// 2×2 average pool with stride 2 over each plane's H×W, floor mode.
Tensor avg_pool2x2(const Tensor& x);

// torch grid_sample(align_corners=True, padding_mode='zeros', bilinear) at pixel coordinates
// (x, y) of one h×w plane: each of the four taps outside the plane contributes zero.
float sample_bilinear_zero(const float* plane, int h, int w, float x, float y);

// RAFT's pyramid lookup. pyramid[l]: the level-l volume (n = H*W planes of Hl×Wl).
// coords: 1×2×H×W, channel 0 = x, channel 1 = y (level-0 pixels).
// Output: 1 × L·(2r+1)² × H × W, channel l·(2r+1)² + (dx+r)·(2r+1) + (dy+r), sampled at
// (x/2^l + dx, y/2^l + dy).
Tensor corr_lookup(const std::vector<Tensor>& pyramid, const Tensor& coords, int radius);

// The same lookup without a volume: fmap2_pyramid[l] is fmap2 (1×C×H×W) 2×2-pooled l times;
// each tap is <fmap1(p), fmap2_l(q)> / sqrt(C), bilinear over q with zero outside.
Tensor corr_lookup_on_the_fly(const Tensor& fmap1, const std::vector<Tensor>& fmap2_pyramid,
                              const Tensor& coords, int radius);

// Context split: hidden = tanh(first hidden_dim channels), context = relu(the rest).
void split_context(const Tensor& x, int hidden_dim, Tensor& hidden, Tensor& context);

// GRU state update: (1 - z) * h + z * q.
Tensor gru_update(const Tensor& h, const Tensor& z, const Tensor& q);

// coords1 += delta (both 1×2×H×W); returns the flow coords1 - coords0 where coords0 is the
// pixel grid (x, y).
Tensor update_coords(Tensor& coords1, const Tensor& delta);

// Convex upsampling. flow: N×2×H×W; mask: N×576×H×W (already scaled by 0.25). Softmax over
// the 9 neighbours k = ky*3 + kx; output pixel (8h+a, 8w+b) uses mask channel k*64 + a*8 + b
// and the neighbour (h+ky-1, w+kx-1) of 8*flow, zero outside. Output N×2×8H×8W.
Tensor convex_upsample(const Tensor& flow, const Tensor& mask);

// 8 * bilinear resize to 8H×8W with align_corners=True (RAFT-small).
Tensor bilinear_upsample8(const Tensor& flow);

// Input preparation: interleaved uint8 RGB (height×width×3, row stride in bytes) padded by edge
// replication (pad_top, pad_bottom, pad_left, pad_right) and normalised to 2*(x/255)-1.
// Output 1×3×(height+pt+pb)×(width+pl+pr).
Tensor prepare_image(const uint8_t* rgb, int height, int width, size_t row_stride, int pad_top,
                     int pad_bottom, int pad_left, int pad_right);

// Forward-backward consistency, the plain twin of raft::consistency_mask: forward and
// backward are 1×2×H×W on the same grid, checked on the crop rows [top, top + h), columns
// [left, left + w). Output 1×1×h×w: 1 where |f + b∘f|² < alpha (|f|² + |b∘f|²) + beta (b∘f
// bilinear at p + f(p) over the crop), 0 there otherwise and where p + f(p) leaves
// [0, w - 1] × [0, h - 1]. `margin`, if given, receives rhs - lhs per pixel (0 outside), so a
// test can tell a pixel on the threshold from a real disagreement.
Tensor consistency_mask(const Tensor& forward, const Tensor& backward, int top, int left, int h,
                        int w, float alpha, float beta, std::vector<double>* margin = nullptr);

}  // namespace vkflow::reference
