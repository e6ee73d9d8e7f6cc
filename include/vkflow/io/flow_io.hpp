// Optical-flow files: Middlebury .flo, KITTI 16-bit PNG and PFM.
//
// Every reader is strict and bounds-checked (they are fuzzed): a malformed file gives a
// kFormat error naming the file and the problem, an unreadable one kIo; never a crash.
// The decode_* functions take the file's bytes (for tests and fuzzing); `name` only
// appears in error messages.
#pragma once

#include <cstdint>
#include <filesystem>
#include <span>
#include <string_view>
#include <vector>

#include "vkflow/error.hpp"

namespace vkflow::io {

struct FlowField {
  int width = 0, height = 0;
  std::vector<float> uv;       // interleaved u, v per pixel, row-major; u right, v down
  std::vector<uint8_t> valid;  // 1 = valid; one entry per pixel
};

// Largest side any reader accepts; bigger headers are treated as corrupt.
inline constexpr int kMaxFlowSide = 1 << 15;
// Largest pixel count of a PNG (compressed data cannot bound the decoded size).
inline constexpr int64_t kMaxPngPixels = int64_t{1} << 26;

// A field of the given size, zero flow, every pixel valid.
FlowField make_flow_field(int width, int height);
// True when the vectors match width × height (and the sizes are positive).
bool is_consistent(const FlowField& flow);

// Middlebury .flo: float 202021.25, int32 width, int32 height, H·W·(u, v), little endian.
// Values with |x| > 1e9 (or non-finite) mark unknown pixels: valid 0, stored flow 0.
// The writer writes invalid pixels as 1e10.
Result<FlowField> decode_flo(std::span<const uint8_t> bytes, std::string_view name = "<memory>");
Result<FlowField> read_flo(const std::filesystem::path& path);
Result<std::vector<uint8_t>> encode_flo(const FlowField& flow);
Status write_flo(const std::filesystem::path& path, const FlowField& flow);

// KITTI: 16-bit RGB PNG, u = (R − 2^15)/64, v = (G − 2^15)/64, B = valid. The decoded u, v
// are kept for invalid pixels too (an estimate's "invalid" pixels still carry values).
// The writer rounds to 1/64 px and clamps to the representable ±512 px.
Result<FlowField> decode_kitti_png(std::span<const uint8_t> bytes,
                                   std::string_view name = "<memory>");
Result<FlowField> read_kitti_png(const std::filesystem::path& path);
Status write_kitti_png(const std::filesystem::path& path, const FlowField& flow);

// PFM: "PF" (3 channels) header, width, height, scale (negative = little endian), rows
// bottom to top. Flow is the first two channels; a PF file whose data holds exactly two
// channels per pixel is read too. "Pf" (one channel) holds no flow: kFormat. PFM has no
// mask, so non-finite values mark invalid pixels (stored flow 0). The writer writes PF,
// 3 channels (third 0), little endian, invalid pixels as NaN.
Result<FlowField> decode_pfm(std::span<const uint8_t> bytes, std::string_view name = "<memory>");
Result<FlowField> read_pfm(const std::filesystem::path& path);
Result<std::vector<uint8_t>> encode_pfm(const FlowField& flow);
Status write_pfm(const std::filesystem::path& path, const FlowField& flow);

// By extension (case-insensitive): .flo, .png (KITTI), .pfm; anything else kUnsupported.
Result<FlowField> read_flow(const std::filesystem::path& path);
Status write_flow(const std::filesystem::path& path, const FlowField& flow);

}  // namespace vkflow::io
