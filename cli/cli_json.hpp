// The JSON the tool prints for machines (`vkflow devices --json`, `vkflow bench --json`): one
// spelling of each object, so the two commands describe a device the same way.
#pragma once

#include <nlohmann/json.hpp>

#include "vkflow/vkflow.hpp"

namespace vkflow::cli {

// A device as the public API describes it: name, uuid, type, versions and the limits that
// decide what fits (field names as in DeviceDescription).
nlohmann::json device_json(const DeviceDescription& device);

}  // namespace vkflow::cli
