// vkflow's host-side helpers, part of the public API: images (read/write), optical-flow files
// (Middlebury .flo, KITTI 16-bit PNG, PFM), the Middlebury colour coding, arrow overlays and
// four-panel figures, metrics (EPE, n-px accuracy, KITTI Fl-all), padding, and readers of the
// standard data-set layouts. Namespace vkflow::host; every function returns Result / Status.
#pragma once

#include "vkflow/io/camera.hpp"
#include "vkflow/io/datasets.hpp"
#include "vkflow/io/file_bytes.hpp"
#include "vkflow/io/flow_io.hpp"
#include "vkflow/io/flow_viz.hpp"
#include "vkflow/io/image_io.hpp"
#include "vkflow/io/metrics.hpp"
#include "vkflow/io/padding.hpp"
