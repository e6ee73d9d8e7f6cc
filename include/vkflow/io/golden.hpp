// Golden recordings: a model's outputs on fixed inputs, recorded on a known-good device and
// checked on a new device or driver. One implementation for every front end (`vkflow golden`,
// the Python package's vkflow.golden).
//
// A recording is a folder: manifest.json (format "vkflow-golden-1") lists the cases; inputs
// are lossless PNGs, outputs Middlebury .flo files (the flow at RAFT's 1/8 grid and at full
// resolution), and the weights are copied in (with a checksum) so the folder is
// self-contained. Every path the manifest names must stay inside the folder.
#pragma once

#include <filesystem>
#include <span>
#include <string>
#include <vector>

#include "vkflow/io/flow_io.hpp"
#include "vkflow/io/image_io.hpp"
#include "vkflow/vkflow.hpp"

namespace vkflow::io {

inline constexpr const char* kGoldenFormat = "vkflow-golden-1";
// px: far above float reordering across devices, far below a wrong kernel.
inline constexpr double kGoldenDefaultTolerance = 1e-3;

// One input pair of a recording (the same size, RGB).
struct GoldenInput {
  std::string name;
  Image image1, image2;
};

// The pairs recorded when none are given: value-noise textures moved by (3, -2) px, at 160x128
// and 197x130 (no padding, and padding on both axes), the same bytes on every machine.
std::vector<GoldenInput> golden_synthetic_inputs();

// One output written by record_golden.
struct GoldenRecordedOutput {
  std::string case_name;
  std::string output;  // "flow_low" or "flow_full"
  int width = 0, height = 0;
};

// Runs `session` (of `engine`) on every input at low and full resolution with `options` (its
// resolution is ignored) and writes the recording into `dir` (created if missing), `weights`
// being the bytes the engine was made from. kInvalidArgument for an empty list or a pair of
// two sizes; the engine's errors as they come.
Result<std::vector<GoldenRecordedOutput>> record_golden(const std::filesystem::path& dir,
                                                        const Engine& engine, Session& session,
                                                        std::span<const uint8_t> weights,
                                                        std::span<const GoldenInput> inputs,
                                                        const EstimateOptions& options);

// A recorded case: its inputs and the outputs to match.
struct GoldenCase {
  std::string name;
  Image image1, image2;
  FlowField expected_low, expected_full;
};

// A recording, read and checked (paths, sizes, the weights' checksum) before any device work.
struct GoldenRecording {
  std::filesystem::path dir;
  std::string recorded_on;  // the recording device's description
  std::filesystem::path weights_file;
  Architecture architecture = Architecture::kSmall;
  EstimateOptions options;  // iterations, correlation and padding as recorded
  std::vector<GoldenCase> cases;
};

// kIo ("not a golden recording") without a readable manifest; kFormat for a malformed one, a
// path leaving the folder, a size that disagrees with the stored files, or weights whose
// checksum differs from the recorded one.
Result<GoldenRecording> read_golden(const std::filesystem::path& dir);

// One output compared with its recording.
struct GoldenOutputCheck {
  std::string case_name;
  std::string output;  // "flow_low" or "flow_full"
  int width = 0, height = 0, recorded_width = 0, recorded_height = 0;
  // End-point difference per pixel (NaN if any pixel is NaN); 0 when the sizes differ.
  double max_difference = 0, mean_difference = 0;
  bool ok = false;  // same size and max_difference <= the tolerance
};

// Runs `session` (an engine made from recording.weights_file) on every case and compares.
Result<std::vector<GoldenOutputCheck>> check_golden(const GoldenRecording& recording,
                                                    Session& session, double tolerance);

}  // namespace vkflow::io
