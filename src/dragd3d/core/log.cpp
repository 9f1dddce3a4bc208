#include "dragd3d/core/log.h"

namespace dragd3d::log {

void set_verbosity(int level) {
  spdlog::set_pattern("%^%l%$: %v");
  spdlog::set_level(level <= 0 ? spdlog::level::warn
                    : level == 1 ? spdlog::level::info
                                 : spdlog::level::debug);
}

}  // namespace dragd3d::log
