// Flow visualisation: the Middlebury colour coding, a wheel legend, arrows, a 2×2 figure.
//
// None of these fail: an inconsistent FlowField or Image is drawn as black (or passed
// through unchanged), and panels or frames of another size are resampled to fit.
#pragma once

#include <array>
#include <cstdint>
#include <optional>

#include "vkflow/io/flow_io.hpp"
#include "vkflow/io/image_io.hpp"

namespace vkflow::io {

struct Rgb {
  uint8_t r = 0, g = 0, b = 0;
  bool operator==(const Rgb&) const = default;
};

enum class Corner { kTopLeft, kTopRight, kBottomLeft, kBottomRight };

// The Middlebury wheel's 55 hues: red→yellow 15, yellow→green 6, green→cyan 4,
// cyan→blue 11, blue→magenta 13, magenta→red 6.
inline constexpr int kColorWheelSize = 55;
const std::array<Rgb, kColorWheelSize>& color_wheel();

// Colour of one flow vector already divided by the maximum radius: hue from
// atan2(−v, −u)/π, saturation from the radius; radius > 1 is dimmed ×0.75. Channels are
// truncated like the reference code (no rounding). Non-finite input is black.
Rgb flow_color(float normalized_u, float normalized_v);

// Largest |flow| over valid, finite pixels (0 when there are none).
float max_flow_radius(const FlowField& flow);

// Colour-codes a flow field. max_radius: the radius that maps to full saturation; pass a
// fixed one for video so colours do not flicker. Without it (or when it is not > 0) the
// maximum over valid pixels is used. Invalid pixels are black; zero flow is white.
Image flow_to_color(const FlowField& flow, std::optional<float> max_radius = {});

// Draws the colour wheel (a disc of diameter `size`, shrunk to fit) into a corner, as the
// key for flow_to_color: the colour at offset (dx, dy) from the centre is that of flow
// (dx, dy), full saturation at the rim.
void draw_color_wheel_legend(Image& image, int size, Corner corner = Corner::kTopRight);

// Copy of `frame` with an arrow every `spacing` flow pixels, from the pixel to where the
// flow (times `scale`) moves it. If the frame and the flow differ in size, arrows are
// placed and sized in frame pixels. Invalid pixels get no arrow.
Image draw_flow_arrows(const Image& frame, const FlowField& flow, int spacing = 16,
                       float scale = 1.f, Rgb color = {255, 255, 255});

// (1 − top_weight)·base + top_weight·top, top resampled to base's size.
Image blend_images(const Image& base, const Image& top, float top_weight = 0.5f);

// A 2×2 grid: frame1 | frame2 over flow_color_image | overlay, every panel at frame1's size.
Image four_panel_figure(const Image& frame1, const Image& frame2, const Image& flow_color_image,
                        const Image& overlay);

}  // namespace vkflow::io
