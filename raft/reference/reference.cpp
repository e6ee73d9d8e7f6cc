// Plain-loop implementations of the RAFT operators. Every function checks its shapes and
// throws through vkflow::fail (internal code; callers at a boundary wrap it with capture()).
//
// Long reductions (conv, instance-norm statistics, correlation dot products, softmax) use
// double accumulators: a float sum over thousands of terms drifts by ~1e-5 relative, which
// would blur the line between a shader bug and the oracle's own rounding.
#include "raft/reference/reference.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "runtime/error.hpp"

namespace vkflow::reference {

namespace {

void require(bool condition, const std::string& message) {
  if (!condition) fail(ErrorCode::kInvalidArgument, "reference: " + message);
}

std::string shape_of(const Tensor& t) {
  return std::to_string(t.n) + "x" + std::to_string(t.c) + "x" + std::to_string(t.h) + "x" +
         std::to_string(t.w);
}

void require_same_shape(const Tensor& a, const Tensor& b, const char* op) {
  require(a.n == b.n && a.c == b.c && a.h == b.h && a.w == b.w,
          std::string(op) + ": shape mismatch " + shape_of(a) + " vs " + shape_of(b));
}

double activate(double v, Activation activation) {
  switch (activation) {
    case Activation::kNone:
      return v;
    case Activation::kRelu:
      return v > 0.0 ? v : 0.0;
    case Activation::kSigmoid:
      return 1.0 / (1.0 + std::exp(-v));
    case Activation::kTanh:
      return std::tanh(v);
  }
  return v;
}

float relu(float v) {
  return v > 0.f ? v : 0.f;
}

// Offsets -r..r of one lookup window, in RAFT's stacking: the x offset is the slow index.
int lookup_channel(int level, int dx, int dy, int radius) {
  const int side = 2 * radius + 1;
  return level * side * side + (dx + radius) * side + (dy + radius);
}

void require_coords(const Tensor& coords) {
  require(coords.n == 1 && coords.c == 2 && coords.h > 0 && coords.w > 0,
          "coords must be 1x2xHxW, got " + shape_of(coords));
}

}  // namespace

Tensor::Tensor(int n_, int c_, int h_, int w_, float fill) : n(n_), c(c_), h(h_), w(w_) {
  require(n_ >= 0 && c_ >= 0 && h_ >= 0 && w_ >= 0, "negative tensor dimension");
  data.assign(static_cast<size_t>(n_) * c_ * h_ * w_, fill);
}

float& Tensor::at(int in, int ic, int y, int x) {
  return data[((static_cast<size_t>(in) * c + ic) * h + y) * w + x];
}

float Tensor::at(int in, int ic, int y, int x) const {
  return data[((static_cast<size_t>(in) * c + ic) * h + y) * w + x];
}

Tensor conv2d(const std::vector<const Tensor*>& inputs, const std::vector<float>& weight,
              const std::vector<float>& bias, int out_c, int kh, int kw, const Conv2dParams& p) {
  require(!inputs.empty(), "conv2d: no inputs");
  for (const Tensor* t : inputs) require(t != nullptr, "conv2d: null input");
  const Tensor& first = *inputs.front();
  int in_c = 0;
  for (const Tensor* t : inputs) {
    require(
        t->n == first.n && t->h == first.h && t->w == first.w,
        "conv2d: concatenated inputs differ in n/h/w: " + shape_of(first) + " vs " + shape_of(*t));
    in_c += t->c;
  }
  require(out_c > 0 && kh > 0 && kw > 0 && p.stride > 0 && p.pad_y >= 0 && p.pad_x >= 0,
          "conv2d: bad kernel, stride or padding");
  require(weight.size() == static_cast<size_t>(out_c) * in_c * kh * kw,
          "conv2d: weight has " + std::to_string(weight.size()) + " values, expected " +
              std::to_string(static_cast<size_t>(out_c) * in_c * kh * kw));
  require(bias.empty() || bias.size() == static_cast<size_t>(out_c),
          "conv2d: bias must be empty or have out_c values");
  const int padded_h = first.h + 2 * p.pad_y;
  const int padded_w = first.w + 2 * p.pad_x;
  require(padded_h >= kh && padded_w >= kw, "conv2d: kernel larger than the padded input");
  const int out_h = (padded_h - kh) / p.stride + 1;
  const int out_w = (padded_w - kw) / p.stride + 1;

  Tensor out(first.n, out_c, out_h, out_w);
  for (int in = 0; in < first.n; ++in) {
    for (int oc = 0; oc < out_c; ++oc) {
      for (int oy = 0; oy < out_h; ++oy) {
        for (int ox = 0; ox < out_w; ++ox) {
          double sum = bias.empty() ? 0.0 : bias[oc];
          int weight_channel = 0;  // channel index within the concatenation
          for (const Tensor* t : inputs) {
            for (int ic = 0; ic < t->c; ++ic, ++weight_channel) {
              for (int ky = 0; ky < kh; ++ky) {
                const int iy = oy * p.stride + ky - p.pad_y;
                if (iy < 0 || iy >= t->h) continue;  // zero padding
                for (int kx = 0; kx < kw; ++kx) {
                  const int ix = ox * p.stride + kx - p.pad_x;
                  if (ix < 0 || ix >= t->w) continue;
                  const size_t wi =
                      ((static_cast<size_t>(oc) * in_c + weight_channel) * kh + ky) * kw + kx;
                  sum += static_cast<double>(weight[wi]) * t->at(in, ic, iy, ix);
                }
              }
            }
          }
          out.at(in, oc, oy, ox) = static_cast<float>(activate(sum, p.activation));
        }
      }
    }
  }
  return out;
}

Tensor instance_norm(const Tensor& x, bool relu_after, float eps) {
  require(x.h > 0 && x.w > 0, "instance_norm: empty plane");
  Tensor out(x.n, x.c, x.h, x.w);
  const double count = static_cast<double>(x.h) * x.w;
  for (int in = 0; in < x.n; ++in) {
    for (int ic = 0; ic < x.c; ++ic) {
      double sum = 0.0;
      for (int y = 0; y < x.h; ++y)
        for (int xx = 0; xx < x.w; ++xx) sum += x.at(in, ic, y, xx);
      const double mean = sum / count;
      double squares = 0.0;  // two passes: no cancellation from E[x²] - E[x]²
      for (int y = 0; y < x.h; ++y)
        for (int xx = 0; xx < x.w; ++xx) {
          const double d = x.at(in, ic, y, xx) - mean;
          squares += d * d;
        }
      const double inv_std = 1.0 / std::sqrt(squares / count + eps);  // biased variance
      for (int y = 0; y < x.h; ++y)
        for (int xx = 0; xx < x.w; ++xx) {
          const float v = static_cast<float>((x.at(in, ic, y, xx) - mean) * inv_std);
          out.at(in, ic, y, xx) = relu_after ? relu(v) : v;
        }
    }
  }
  return out;
}

Tensor batch_norm(const Tensor& x, const std::vector<float>& gamma, const std::vector<float>& beta,
                  const std::vector<float>& mean, const std::vector<float>& var, float eps) {
  const size_t channels = static_cast<size_t>(x.c);
  require(gamma.size() == channels && beta.size() == channels && mean.size() == channels &&
              var.size() == channels,
          "batch_norm: statistics must have one value per channel");
  Tensor out(x.n, x.c, x.h, x.w);
  for (int in = 0; in < x.n; ++in)
    for (int ic = 0; ic < x.c; ++ic) {
      const double scale = gamma[ic] / std::sqrt(static_cast<double>(var[ic]) + eps);
      for (int y = 0; y < x.h; ++y)
        for (int xx = 0; xx < x.w; ++xx)
          out.at(in, ic, y, xx) =
              static_cast<float>((x.at(in, ic, y, xx) - mean[ic]) * scale + beta[ic]);
    }
  return out;
}

Tensor add_relu(const Tensor& a, const Tensor& b) {
  require_same_shape(a, b, "add_relu");
  Tensor out(a.n, a.c, a.h, a.w);
  for (size_t i = 0; i < a.size(); ++i) out.data[i] = relu(a.data[i] + b.data[i]);
  return out;
}

Tensor multiply(const Tensor& a, const Tensor& b) {
  require_same_shape(a, b, "multiply");
  Tensor out(a.n, a.c, a.h, a.w);
  for (size_t i = 0; i < a.size(); ++i) out.data[i] = a.data[i] * b.data[i];
  return out;
}

Tensor correlation_volume(const Tensor& f1, const Tensor& f2) {
  require_same_shape(f1, f2, "correlation_volume");
  require(f1.n == 1 && f1.c > 0, "correlation_volume: maps must be 1xCxHxW with C > 0");
  const double inv_sqrt_c = 1.0 / std::sqrt(static_cast<double>(f1.c));
  Tensor out(f1.h * f1.w, 1, f1.h, f1.w);
  for (int py = 0; py < f1.h; ++py)
    for (int px = 0; px < f1.w; ++px) {
      const int plane = py * f1.w + px;
      for (int qy = 0; qy < f2.h; ++qy)
        for (int qx = 0; qx < f2.w; ++qx) {
          double dot = 0.0;
          for (int ic = 0; ic < f1.c; ++ic)
            dot += static_cast<double>(f1.at(0, ic, py, px)) * f2.at(0, ic, qy, qx);
          out.at(plane, 0, qy, qx) = static_cast<float>(dot * inv_sqrt_c);
        }
    }
  return out;
}

Tensor avg_pool2x2(const Tensor& x) {
  Tensor out(x.n, x.c, x.h / 2, x.w / 2);  // floor mode: an odd last row/column is dropped
  for (int in = 0; in < x.n; ++in)
    for (int ic = 0; ic < x.c; ++ic)
      for (int y = 0; y < out.h; ++y)
        for (int xx = 0; xx < out.w; ++xx) {
          const double sum = static_cast<double>(x.at(in, ic, 2 * y, 2 * xx)) +
                             x.at(in, ic, 2 * y, 2 * xx + 1) + x.at(in, ic, 2 * y + 1, 2 * xx) +
                             x.at(in, ic, 2 * y + 1, 2 * xx + 1);
          out.at(in, ic, y, xx) = static_cast<float>(sum * 0.25);
        }
  return out;
}

float sample_bilinear_zero(const float* plane, int h, int w, float x, float y) {
  // Every tap is outside (and floor() below would overflow int) unless -1 < x < w and
  // -1 < y < h; written with '!' so that NaN coordinates also give zero.
  if (!(x > -1.f && x < static_cast<float>(w) && y > -1.f && y < static_cast<float>(h))) return 0.f;
  const float x0f = std::floor(x), y0f = std::floor(y);
  const int x0 = static_cast<int>(x0f), y0 = static_cast<int>(y0f);
  // The same products torch's grid_sampler forms, in float.
  const float wx1 = x - x0f, wx0 = (x0f + 1.f) - x;
  const float wy1 = y - y0f, wy0 = (y0f + 1.f) - y;
  auto tap = [&](int tx, int ty) -> float {
    if (tx < 0 || tx >= w || ty < 0 || ty >= h) return 0.f;  // zero padding, no renormalising
    return plane[static_cast<size_t>(ty) * w + tx];
  };
  return tap(x0, y0) * (wx0 * wy0) + tap(x0 + 1, y0) * (wx1 * wy0) + tap(x0, y0 + 1) * (wx0 * wy1) +
         tap(x0 + 1, y0 + 1) * (wx1 * wy1);
}

Tensor corr_lookup(const std::vector<Tensor>& pyramid, const Tensor& coords, int radius) {
  require_coords(coords);
  require(!pyramid.empty() && radius >= 0, "corr_lookup: empty pyramid or negative radius");
  const int pixels = coords.h * coords.w;
  for (const Tensor& level : pyramid)
    require(level.n == pixels && level.c == 1 && level.h > 0 && level.w > 0,
            "corr_lookup: each level needs H*W = " + std::to_string(pixels) +
                " non-empty planes, got " + shape_of(level));
  const int side = 2 * radius + 1;
  const int levels = static_cast<int>(pyramid.size());
  Tensor out(1, levels * side * side, coords.h, coords.w);
  for (int l = 0; l < levels; ++l) {
    const Tensor& volume = pyramid[l];
    const float scale = std::ldexp(1.f, -l);  // 1 / 2^l, exact in float
    const size_t plane_size = static_cast<size_t>(volume.h) * volume.w;
    for (int y = 0; y < coords.h; ++y)
      for (int x = 0; x < coords.w; ++x) {
        const float* plane =
            volume.data.data() + static_cast<size_t>(y * coords.w + x) * plane_size;
        const float cx = coords.at(0, 0, y, x) * scale;
        const float cy = coords.at(0, 1, y, x) * scale;
        for (int dx = -radius; dx <= radius; ++dx)
          for (int dy = -radius; dy <= radius; ++dy)
            out.at(0, lookup_channel(l, dx, dy, radius), y, x) =
                sample_bilinear_zero(plane, volume.h, volume.w, cx + static_cast<float>(dx),
                                     cy + static_cast<float>(dy));
      }
  }
  return out;
}

Tensor corr_lookup_on_the_fly(const Tensor& fmap1, const std::vector<Tensor>& fmap2_pyramid,
                              const Tensor& coords, int radius) {
  require_coords(coords);
  require(fmap1.n == 1 && fmap1.c > 0 && fmap1.h == coords.h && fmap1.w == coords.w,
          "corr_lookup_on_the_fly: fmap1 " + shape_of(fmap1) + " does not match coords " +
              shape_of(coords));
  require(!fmap2_pyramid.empty() && radius >= 0,
          "corr_lookup_on_the_fly: empty pyramid or negative radius");
  for (const Tensor& level : fmap2_pyramid)
    require(level.n == 1 && level.c == fmap1.c && level.h > 0 && level.w > 0,
            "corr_lookup_on_the_fly: fmap2 level " + shape_of(level) + " does not match fmap1");
  const double inv_sqrt_c = 1.0 / std::sqrt(static_cast<double>(fmap1.c));
  const int side = 2 * radius + 1;
  const int levels = static_cast<int>(fmap2_pyramid.size());
  Tensor out(1, levels * side * side, coords.h, coords.w);
  for (int l = 0; l < levels; ++l) {
    const Tensor& f2 = fmap2_pyramid[l];
    const float scale = std::ldexp(1.f, -l);
    for (int y = 0; y < coords.h; ++y)
      for (int x = 0; x < coords.w; ++x) {
        // The correlation with one fmap2 pixel, zero outside: the same taps and weights as
        // sample_bilinear_zero applied to a volume plane.
        auto corr_at = [&](int qx, int qy) -> double {
          if (qx < 0 || qx >= f2.w || qy < 0 || qy >= f2.h) return 0.0;
          double dot = 0.0;
          for (int ic = 0; ic < fmap1.c; ++ic)
            dot += static_cast<double>(fmap1.at(0, ic, y, x)) * f2.at(0, ic, qy, qx);
          return dot * inv_sqrt_c;
        };
        const float cx = coords.at(0, 0, y, x) * scale;
        const float cy = coords.at(0, 1, y, x) * scale;
        for (int dx = -radius; dx <= radius; ++dx)
          for (int dy = -radius; dy <= radius; ++dy) {
            const float sx = cx + static_cast<float>(dx), sy = cy + static_cast<float>(dy);
            double value = 0.0;
            if (sx > -1.f && sx < static_cast<float>(f2.w) && sy > -1.f &&
                sy < static_cast<float>(f2.h)) {
              const double x0f = std::floor(sx), y0f = std::floor(sy);
              const int x0 = static_cast<int>(x0f), y0 = static_cast<int>(y0f);
              const double wx1 = sx - x0f, wx0 = 1.0 - wx1;
              const double wy1 = sy - y0f, wy0 = 1.0 - wy1;
              value = corr_at(x0, y0) * wx0 * wy0 + corr_at(x0 + 1, y0) * wx1 * wy0 +
                      corr_at(x0, y0 + 1) * wx0 * wy1 + corr_at(x0 + 1, y0 + 1) * wx1 * wy1;
            }
            out.at(0, lookup_channel(l, dx, dy, radius), y, x) = static_cast<float>(value);
          }
      }
  }
  return out;
}

void split_context(const Tensor& x, int hidden_dim, Tensor& hidden, Tensor& context) {
  require(hidden_dim > 0 && hidden_dim < x.c, "split_context: hidden_dim " +
                                                  std::to_string(hidden_dim) + " must lie in (0, " +
                                                  std::to_string(x.c) + ")");
  hidden = Tensor(x.n, hidden_dim, x.h, x.w);
  context = Tensor(x.n, x.c - hidden_dim, x.h, x.w);
  for (int in = 0; in < x.n; ++in)
    for (int ic = 0; ic < x.c; ++ic)
      for (int y = 0; y < x.h; ++y)
        for (int xx = 0; xx < x.w; ++xx) {
          const float v = x.at(in, ic, y, xx);
          if (ic < hidden_dim)
            hidden.at(in, ic, y, xx) = std::tanh(v);
          else
            context.at(in, ic - hidden_dim, y, xx) = relu(v);
        }
}

Tensor gru_update(const Tensor& h, const Tensor& z, const Tensor& q) {
  require_same_shape(h, z, "gru_update");
  require_same_shape(h, q, "gru_update");
  Tensor out(h.n, h.c, h.h, h.w);
  for (size_t i = 0; i < h.size(); ++i)
    out.data[i] = (1.f - z.data[i]) * h.data[i] + z.data[i] * q.data[i];
  return out;
}

Tensor update_coords(Tensor& coords1, const Tensor& delta) {
  require_same_shape(coords1, delta, "update_coords");
  require(coords1.c == 2, "update_coords: coords must have 2 channels");
  Tensor flow(coords1.n, 2, coords1.h, coords1.w);
  for (int in = 0; in < coords1.n; ++in)
    for (int y = 0; y < coords1.h; ++y)
      for (int x = 0; x < coords1.w; ++x) {
        float& cx = coords1.at(in, 0, y, x);
        float& cy = coords1.at(in, 1, y, x);
        cx += delta.at(in, 0, y, x);
        cy += delta.at(in, 1, y, x);
        flow.at(in, 0, y, x) = cx - static_cast<float>(x);
        flow.at(in, 1, y, x) = cy - static_cast<float>(y);
      }
  return flow;
}

Tensor convex_upsample(const Tensor& flow, const Tensor& mask) {
  require(flow.c == 2, "convex_upsample: flow must have 2 channels");
  require(mask.n == flow.n && mask.c == 9 * 64 && mask.h == flow.h && mask.w == flow.w,
          "convex_upsample: mask " + shape_of(mask) + " does not match flow " + shape_of(flow));
  Tensor out(flow.n, 2, 8 * flow.h, 8 * flow.w);
  for (int in = 0; in < flow.n; ++in)
    for (int y = 0; y < flow.h; ++y)
      for (int x = 0; x < flow.w; ++x)
        for (int a = 0; a < 8; ++a)
          for (int b = 0; b < 8; ++b) {
            // Softmax over the 9 neighbours, shifted by the maximum so exp cannot overflow.
            double logits[9];
            double max_logit = -INFINITY;
            for (int k = 0; k < 9; ++k) {
              logits[k] = mask.at(in, k * 64 + a * 8 + b, y, x);
              max_logit = std::max(max_logit, logits[k]);
            }
            double weights[9];
            double total = 0.0;
            for (int k = 0; k < 9; ++k) {
              weights[k] = std::exp(logits[k] - max_logit);
              total += weights[k];
            }
            double u = 0.0, v = 0.0;
            for (int ky = 0; ky < 3; ++ky)
              for (int kx = 0; kx < 3; ++kx) {
                const int ny = y + ky - 1, nx = x + kx - 1;
                if (ny < 0 || ny >= flow.h || nx < 0 || nx >= flow.w) continue;  // zero flow
                const double weight = weights[ky * 3 + kx] / total;
                u += weight * (8.0 * flow.at(in, 0, ny, nx));
                v += weight * (8.0 * flow.at(in, 1, ny, nx));
              }
            out.at(in, 0, 8 * y + a, 8 * x + b) = static_cast<float>(u);
            out.at(in, 1, 8 * y + a, 8 * x + b) = static_cast<float>(v);
          }
  return out;
}

Tensor bilinear_upsample8(const Tensor& flow) {
  require(flow.h > 0 && flow.w > 0, "bilinear_upsample8: empty flow");
  const int out_h = 8 * flow.h, out_w = 8 * flow.w;
  // align_corners=True: output index o maps to o * (in - 1) / (out - 1), so the corner
  // pixels land exactly on the input corners.
  auto source = [](int o, int in_size, int out_size) -> double {
    return static_cast<double>(o) * (in_size - 1) / (out_size - 1);
  };
  Tensor out(flow.n, flow.c, out_h, out_w);
  for (int in = 0; in < flow.n; ++in)
    for (int ic = 0; ic < flow.c; ++ic)
      for (int oy = 0; oy < out_h; ++oy) {
        const double sy = source(oy, flow.h, out_h);
        const int y0 = std::min(static_cast<int>(sy), flow.h - 1);
        const int y1 = std::min(y0 + 1, flow.h - 1);
        const double ly = sy - y0;
        for (int ox = 0; ox < out_w; ++ox) {
          const double sx = source(ox, flow.w, out_w);
          const int x0 = std::min(static_cast<int>(sx), flow.w - 1);
          const int x1 = std::min(x0 + 1, flow.w - 1);
          const double lx = sx - x0;
          const double top = (1.0 - lx) * flow.at(in, ic, y0, x0) + lx * flow.at(in, ic, y0, x1);
          const double bottom = (1.0 - lx) * flow.at(in, ic, y1, x0) + lx * flow.at(in, ic, y1, x1);
          out.at(in, ic, oy, ox) = static_cast<float>(8.0 * ((1.0 - ly) * top + ly * bottom));
        }
      }
  return out;
}

Tensor prepare_image(const uint8_t* rgb, int height, int width, size_t row_stride, int pad_top,
                     int pad_bottom, int pad_left, int pad_right) {
  require(rgb != nullptr && height > 0 && width > 0, "prepare_image: empty image");
  require(row_stride >= static_cast<size_t>(width) * 3, "prepare_image: row stride too small");
  require(pad_top >= 0 && pad_bottom >= 0 && pad_left >= 0 && pad_right >= 0,
          "prepare_image: negative padding");
  const int out_h = height + pad_top + pad_bottom;
  const int out_w = width + pad_left + pad_right;
  Tensor out(1, 3, out_h, out_w);
  for (int y = 0; y < out_h; ++y) {
    const int sy = std::clamp(y - pad_top, 0, height - 1);  // edge replication
    for (int x = 0; x < out_w; ++x) {
      const int sx = std::clamp(x - pad_left, 0, width - 1);
      const uint8_t* pixel =
          rgb + static_cast<size_t>(sy) * row_stride + static_cast<size_t>(sx) * 3;
      for (int ch = 0; ch < 3; ++ch)
        out.at(0, ch, y, x) = 2.f * (static_cast<float>(pixel[ch]) / 255.f) - 1.f;  // as torch
    }
  }
  return out;
}

Tensor consistency_mask(const Tensor& forward, const Tensor& backward, int top, int left, int h,
                        int w, float alpha, float beta, std::vector<double>* margin) {
  require(forward.n == 1 && forward.c == 2 && backward.n == 1 && backward.c == 2 &&
              forward.h == backward.h && forward.w == backward.w,
          "consistency_mask: flows must both be 1x2xHxW");
  require(h > 0 && w > 0 && top >= 0 && left >= 0 && top + h <= forward.h && left + w <= forward.w,
          "consistency_mask: crop outside the flow");
  Tensor out(1, 1, h, w);
  if (margin) margin->assign(size_t(h) * w, 0.0);
  auto b_at = [&](int c, int x, int y) { return backward.at(0, c, top + y, left + x); };
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const float fu = forward.at(0, 0, top + y, left + x);
      const float fv = forward.at(0, 1, top + y, left + x);
      const float qx = float(x) + fu, qy = float(y) + fv;
      if (!(qx >= 0.f && qx <= float(w - 1) && qy >= 0.f && qy <= float(h - 1))) continue;
      const int x0 = int(std::floor(qx)), y0 = int(std::floor(qy));
      const int x1 = std::min(x0 + 1, w - 1), y1 = std::min(y0 + 1, h - 1);
      const float wx1 = qx - float(x0), wx0 = 1.f - wx1;
      const float wy1 = qy - float(y0), wy0 = 1.f - wy1;
      float b[2];
      for (int c = 0; c < 2; ++c)
        b[c] = b_at(c, x0, y0) * (wx0 * wy0) + b_at(c, x1, y0) * (wx1 * wy0) +
               b_at(c, x0, y1) * (wx0 * wy1) + b_at(c, x1, y1) * (wx1 * wy1);
      const float du = fu + b[0], dv = fv + b[1];
      const float lhs = du * du + dv * dv;
      const float rhs = alpha * ((fu * fu + fv * fv) + (b[0] * b[0] + b[1] * b[1])) + beta;
      out.at(0, 0, y, x) = lhs < rhs ? 1.f : 0.f;
      if (margin) (*margin)[size_t(y) * w + x] = double(rhs) - double(lhs);
    }
  return out;
}

}  // namespace vkflow::reference
