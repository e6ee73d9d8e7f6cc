// The default model's lookup with its inputs passed in (Engine::default_weights_path gives it
// $VKFLOW_WEIGHTS and the built-in locations), so a test can try candidates it controls.
// Internal to the library: not installed, not exported from libvkflow.so.
#pragma once

#include <filesystem>
#include <vector>

#include "vkflow/vkflow.hpp"

namespace vkflow::api {

// `variable` (the value of $VKFLOW_WEIGHTS; null or empty when unset) is the answer, or an
// error when it names no file; without it, the first of `candidates` that is a file; else an
// error that lists them. Every error carries ErrorHint::kPassWeights.
Result<std::filesystem::path> find_default_weights(
    const char* variable, const std::vector<std::filesystem::path>& candidates);

}  // namespace vkflow::api
