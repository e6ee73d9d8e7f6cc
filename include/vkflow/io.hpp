// vkflow's io library (libvkflow_io, CMake vkflow::io, pkg-config vkflow-io), separate from the
// core engine so that only its users link OpenCV: images (read/write), optical-flow files
// (Middlebury .flo, KITTI 16-bit PNG, PFM), the Middlebury colour coding, arrow overlays and
// four-panel figures, metrics (EPE, n-px accuracy, KITTI Fl-all), camera models and fisheye
// conversion, and readers of the standard data-set layouts. Namespace vkflow::io; every
// function returns Result / Status. The headers themselves need no OpenCV.
#pragma once

#include "vkflow/io/camera.hpp"
#include "vkflow/io/datasets.hpp"
#include "vkflow/io/file_bytes.hpp"
#include "vkflow/io/flow_io.hpp"
#include "vkflow/io/flow_viz.hpp"
#include "vkflow/io/image_io.hpp"
#include "vkflow/io/metrics.hpp"
#include "vkflow/io/resample.hpp"
