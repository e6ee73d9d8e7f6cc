// PyTorch checkpoints given as weights: converted on the fly with the project's converter.
#pragma once

#include <filesystem>

namespace vkflow::cli {

// The vkflow weights of the PyTorch RAFT checkpoint `checkpoint` (the authors' .pth or a
// torchvision state dict): converted once with convert.py by $VKFLOW_PYTHON if set, else by
// the first of python3 and /usr/bin/python3 that has torch, kept in the user's cache
// ($XDG_CACHE_HOME/vkflow, else ~/.cache/vkflow) under a name derived from the file's bytes,
// and reused after that. Throws, with the command that converts it by hand, when that fails.
std::filesystem::path converted_checkpoint(const std::filesystem::path& checkpoint);

}  // namespace vkflow::cli
