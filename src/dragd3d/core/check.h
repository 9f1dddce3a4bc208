// Always-on checks that throw a typed dragd3d error with a formatted message.
#pragma once

#include <spdlog/fmt/fmt.h>

#include "dragd3d/core/error.h"

/// Throws `ErrorType(fmt::format(...))` when `cond` is false. Never compiled out.
#define DRAGD3D_CHECK_AS(ErrorType, cond, ...)                 \
  do {                                                          \
    if (!(cond)) throw ErrorType(fmt::format(__VA_ARGS__));     \
  } while (false)

/// Throws `dragd3d::InvalidInput` with the formatted message when `cond` is false.
#define DRAGD3D_CHECK(cond, ...) DRAGD3D_CHECK_AS(::dragd3d::InvalidInput, cond, __VA_ARGS__)
