// Logging for the library: spdlog, one logger, level set by the CLI (--quiet, --verbose).
#pragma once

#include <spdlog/spdlog.h>

namespace dragd3d::log {

using spdlog::debug;
using spdlog::error;
using spdlog::info;
using spdlog::warn;

/// Sets the global level: 0 = warnings only, 1 = info (default), 2 = debug.
void set_verbosity(int level);

}  // namespace dragd3d::log
