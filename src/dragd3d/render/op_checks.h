// Internal: argument checks shared by the render operators ("rasterize: tri must have shape
// [F, 3], got [F, 4]").
#pragma once

#include <ATen/core/Tensor.h>

#include <sstream>
#include <string>

#include "dragd3d/core/check.h"

namespace dragd3d::detail {

inline std::string shape_str(const at::Tensor& t) {
  std::ostringstream s;
  s << '[';
  for (int64_t i = 0; i < t.dim(); ++i) s << (i ? ", " : "") << t.size(i);
  s << ']';
  return s.str();
}

/// Checks that `t` is defined, has `dim` dimensions and, where sizes[i] >= 0, that size.
inline void check_shape(const char* op, const char* arg, const at::Tensor& t, std::initializer_list<int64_t> sizes,
                        const char* expected) {
  DRAGD3D_CHECK(t.defined(), "{}: {} is undefined (expected {})", op, arg, expected);
  bool ok = t.dim() == static_cast<int64_t>(sizes.size());
  int64_t i = 0;
  for (int64_t s : sizes) {
    if (ok && s >= 0 && t.size(i) != s) ok = false;
    ++i;
  }
  DRAGD3D_CHECK(ok, "{}: {} must have shape {}, got {}", op, arg, expected, shape_str(t));
}

inline void check_floating(const char* op, const char* arg, const at::Tensor& t) {
  DRAGD3D_CHECK(t.scalar_type() == at::kFloat || t.scalar_type() == at::kDouble,
                "{}: {} must be float32 or float64, got {}", op, arg, std::string(c10::toString(t.scalar_type())));
}

inline void check_same(const char* op, const char* arg, const at::Tensor& t, const at::Tensor& ref,
                       const char* ref_name) {
  DRAGD3D_CHECK(t.scalar_type() == ref.scalar_type(), "{}: {} must have the dtype of {} ({}), got {}", op, arg,
                ref_name, std::string(c10::toString(ref.scalar_type())), std::string(c10::toString(t.scalar_type())));
  DRAGD3D_CHECK(t.device() == ref.device(), "{}: {} must be on the device of {} ({}), got {}", op, arg, ref_name,
                ref.device().str(), t.device().str());
}

}  // namespace dragd3d::detail
