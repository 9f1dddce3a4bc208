// A mesh as the editor receives it (docs/serve.md "The mesh"): positions and faces as base64
// little-endian arrays, per-corner UVs and normals, vertex colours, per-face materials with their
// colour and texture URL, and the bounding box.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "dragd3d/mesh/mesh.h"

namespace dragd3d::serve {

/// `texture_url(path)` gives the URL of a texture file, or "" when it is not servable.
nlohmann::json mesh_payload(const Mesh& mesh, const std::string& relative_path,
                            const std::function<std::string(const std::filesystem::path&)>& texture_url);

/// Base64 of the values of `m` (row-major) as little-endian float32 / float64.
std::string base64_f32(const Eigen::MatrixXd& m);
std::string base64_f64(const Eigen::MatrixXd& m);
/// Base64 of little-endian uint32 values.
std::string base64_u32(const std::vector<int>& values);

}  // namespace dragd3d::serve
