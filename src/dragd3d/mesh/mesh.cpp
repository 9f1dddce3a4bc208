#include "dragd3d/mesh/mesh.h"

#include "dragd3d/core/check.h"

namespace dragd3d {

std::pair<Eigen::Vector3d, Eigen::Vector3d> bounding_box(const Eigen::MatrixXd& V) {
  DRAGD3D_CHECK(V.rows() > 0 && V.cols() == 3, "bounding_box: V must be #V×3 with #V > 0, got {}×{}",
                V.rows(), V.cols());
  return {V.colwise().minCoeff().transpose(), V.colwise().maxCoeff().transpose()};
}

double bounding_box_diagonal(const Eigen::MatrixXd& V) {
  const auto [lo, hi] = bounding_box(V);
  return (hi - lo).norm();
}

}  // namespace dragd3d
