#include "dragd3d/render/render_backend.h"

#include "dragd3d/core/check.h"

namespace dragd3d {

RenderBackend parse_render_backend(const std::string& name, const std::string& field) {
  if (name == "auto") return RenderBackend::Auto;
  if (name == "cpu") return RenderBackend::Cpu;
  if (name == "tensor") return RenderBackend::Tensor;
  throw InvalidInput(fmt::format("{} = \"{}\": expected \"auto\", \"cpu\" or \"tensor\"", field, name));
}

Rasterizer parse_rasterizer(const std::string& name, const std::string& field) {
  if (name == "auto") return Rasterizer::Auto;
  if (name == "cpu") return Rasterizer::Cpu;
  if (name == "cuda") return Rasterizer::Cuda;
  throw InvalidInput(fmt::format("{} = \"{}\": expected \"auto\", \"cpu\" or \"cuda\"", field, name));
}

std::string to_string(RenderBackend backend) {
  switch (backend) {
    case RenderBackend::Cpu: return "cpu";
    case RenderBackend::Tensor: return "tensor";
    case RenderBackend::Auto: break;
  }
  return "auto";
}

std::string to_string(Rasterizer rasterizer) {
  switch (rasterizer) {
    case Rasterizer::Cpu: return "cpu";
    case Rasterizer::Cuda: return "cuda";
    case Rasterizer::Auto: break;
  }
  return "auto";
}

namespace detail {

bool use_tensor_backend(RenderBackend backend, bool cpu, const char* op, const std::string& device) {
  switch (backend) {
    case RenderBackend::Tensor: return true;
    case RenderBackend::Cpu:
      DRAGD3D_CHECK(cpu, "{}: render_backend cpu needs CPU tensors, got {} (use render_backend tensor or auto)", op,
                    device);
      return false;
    case RenderBackend::Auto: break;
  }
  return !cpu;
}

}  // namespace detail

}  // namespace dragd3d
