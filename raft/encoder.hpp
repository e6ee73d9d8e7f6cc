// RAFT's feature and context encoders (BasicEncoder / SmallEncoder): a 7×7 stride-2 stem,
// three stages of residual blocks, a final 1×1 conv; 1/8 of the input size.
#pragma once

#include <string>

#include "raft/model.hpp"
#include "raft/workspace.hpp"

namespace vkflow::raft {

// Records `encoder` on `image` into the tensor named `output`. Temporaries are named after
// `prefix` and their shape, so runs with the same prefix share them: of one encoder (one image
// each) or of both (the feature and context encoders have the same stages). `half`: the
// temporaries are 16-bit floats where the device reads them as texels (Precision::kFp16); the
// output stays fp32.
DeviceTensor& record_encoder(Recorder& rec, const Encoder& encoder, const DeviceTensor& image,
                             const std::string& prefix, const std::string& output, bool half);

}  // namespace vkflow::raft
