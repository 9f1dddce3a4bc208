// A scoped setting of dragd3d::onednn_products() for the tests of both product paths.
#pragma once

#include "dragd3d/diffusion/attention_backend.h"

namespace dragd3d::test {

struct OneDnnProducts {
  explicit OneDnnProducts(bool on) : saved(onednn_products()) { set_onednn_products(on); }
  ~OneDnnProducts() { set_onednn_products(saved); }
  OneDnnProducts(const OneDnnProducts&) = delete;
  OneDnnProducts& operator=(const OneDnnProducts&) = delete;
  bool saved;
};

}  // namespace dragd3d::test
