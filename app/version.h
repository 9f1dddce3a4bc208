// What `dragd3d --version` prints: the version, the git commit it was built from, the LibTorch it
// was built against and whether CUDA is compiled in (dragd3d's kernels and LibTorch's).
#pragma once
#include <string>

namespace dragd3d::app {

/// Several lines, the first "dragd3d <version> (<commit>)"; no trailing newline.
std::string version_text();

}  // namespace dragd3d::app
