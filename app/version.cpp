#include "version.h"

#include <ATen/Context.h>
#include <torch/version.h>

#include "dragd3d_build_info.h"

namespace dragd3d::app {

std::string version_text() {
  std::string text = "dragd3d " DRAGD3D_VERSION_STRING " (commit " DRAGD3D_GIT_COMMIT ")\n";
  text += "LibTorch " TORCH_VERSION;
  text += at::hasCUDA() ? ", with CUDA\n" : ", CPU only\n";
#ifdef DRAGD3D_HAVE_CUDA
  text += "CUDA: compiled in (dragd3d's CUDA rasteriser and LibTorch's CUDA)";
#else
  text += "CUDA: not compiled in (configure with -DDRAGD3D_CUDA=ON against a CUDA LibTorch)";
#endif
  return text;
}

}  // namespace dragd3d::app
