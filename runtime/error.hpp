// The error types live in the public header; every layer uses them.
#pragma once

#include "vkflow/error.hpp"
