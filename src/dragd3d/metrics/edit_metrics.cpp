#include "dragd3d/metrics/edit_metrics.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <iterator>
#include <limits>

#include "dragd3d/core/check.h"
#include "dragd3d/core/error.h"
#include "dragd3d/mesh/mesh.h"
#include "dragd3d/mesh/topology.h"
#include "dragd3d/metrics/self_intersections.h"

namespace dragd3d {

namespace {

using nlohmann::json;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

Eigen::Vector3d row3(const Eigen::MatrixXd& V, Eigen::Index i) { return V.row(i).transpose(); }

Summary summarise(std::vector<double> x) {
  Summary s;
  if (x.empty()) return s;
  std::sort(x.begin(), x.end());
  double sum = 0;
  for (double v : x) sum += v;
  s.mean = sum / static_cast<double>(x.size());
  // Nearest rank: the ceil(0.95·n)-th smallest value.
  const auto rank = static_cast<size_t>(std::ceil(0.95 * static_cast<double>(x.size())));
  s.p95 = x[std::max<size_t>(rank, 1) - 1];
  s.min = x.front();
  s.max = x.back();
  return s;
}

json number(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }
json number(const std::optional<double>& v) { return v ? number(*v) : json(nullptr); }
json number(const std::optional<int>& v) { return v ? json(*v) : json(nullptr); }
json summary_json(const Summary& s) {
  return {{"mean", number(s.mean)}, {"p95", number(s.p95)}, {"min", number(s.min)}, {"max", number(s.max)}};
}

/// Sorted, unique face indices, each checked against #F; `what` names the list in messages.
std::vector<int> face_list(const std::vector<int>& faces, Eigen::Index nf, const char* what) {
  std::vector<int> out = faces;
  for (size_t i = 0; i < out.size(); ++i)
    DRAGD3D_CHECK(out[i] >= 0 && out[i] < nf, "metrics: {}[{}] = {} is out of range (the mesh has {} faces)", what, i,
                  out[i], nf);
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

}  // namespace

Eigen::MatrixXd deformation_singular_values(const Eigen::MatrixXd& V0, const Eigen::MatrixXd& V1,
                                            const Eigen::MatrixXi& F, Eigen::VectorXd* isometry_deviation) {
  DRAGD3D_CHECK(V0.rows() == V1.rows() && V0.cols() == 3 && V1.cols() == 3,
                "deformation_singular_values: V0 and V1 must both be #V×3, got {}×{} and {}×{}", V0.rows(), V0.cols(),
                V1.rows(), V1.cols());
  const Eigen::Index nf = F.rows();
  Eigen::MatrixXd sigma(nf, 2);
  if (isometry_deviation) isometry_deviation->resize(nf);
  for (Eigen::Index f = 0; f < nf; ++f) {
    const Eigen::Vector3d p0 = row3(V0, F(f, 0)), e1 = row3(V0, F(f, 1)) - p0, e2 = row3(V0, F(f, 2)) - p0;
    const double a = e1.norm(), twice_area = e1.cross(e2).norm();
    const double scale2 = std::max({e1.squaredNorm(), e2.squaredNorm(), (e2 - e1).squaredNorm()});
    // Zero-area (or numerically flat) input faces have no 2-D frame: not measured.
    if (!(a > 0) || !(twice_area > 1e-12 * scale2)) {
      sigma.row(f).setConstant(kNaN);
      if (isometry_deviation) (*isometry_deviation)[f] = kNaN;
      continue;
    }
    // Input corners in the face's frame: u0 = 0, u1 = (a, 0), u2 = (x2, y2).
    const double x2 = e1.dot(e2) / a, y2 = twice_area / a;
    Eigen::Matrix2d D0;
    D0 << a, x2, 0, y2;
    Eigen::Matrix<double, 3, 2> D1;
    const Eigen::Vector3d q0 = row3(V1, F(f, 0));
    D1.col(0) = row3(V1, F(f, 1)) - q0;
    D1.col(1) = row3(V1, F(f, 2)) - q0;
    const Eigen::Matrix<double, 3, 2> J = D1 * D0.inverse();
    const Eigen::Matrix2d G = J.transpose() * J;
    // σ1² is the larger eigenvalue of the 2×2 symmetric JᵀJ; σ2 comes from σ1σ2 = ‖J₀ × J₁‖
    // (the area ratio), which keeps its accuracy when the result face nearly collapses (the
    // smaller eigenvalue would lose it to cancellation).
    const double half_trace = 0.5 * (G(0, 0) + G(1, 1));
    const double root = std::hypot(0.5 * (G(0, 0) - G(1, 1)), G(0, 1));
    const double product = J.col(0).cross(J.col(1)).norm();
    sigma(f, 0) = std::sqrt(half_trace + root);
    sigma(f, 1) = sigma(f, 0) > 0 ? std::min(product / sigma(f, 0), sigma(f, 0)) : 0.0;
    if (isometry_deviation) (*isometry_deviation)[f] = (G - Eigen::Matrix2d::Identity()).norm();
  }
  return sigma;
}

double signed_volume(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F) {
  double six_v = 0;
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    six_v += row3(V, F(f, 0)).dot(row3(V, F(f, 1)).cross(row3(V, F(f, 2))));
  return six_v / 6.0;
}

EditMetrics compute_edit_metrics(const Eigen::MatrixXd& V0, const Eigen::MatrixXi& F0, const Eigen::MatrixXd& V1,
                                 const Eigen::MatrixXi& F1, const MetricsOptions& options) {
  DRAGD3D_CHECK(V0.cols() == 3 && V1.cols() == 3 && F0.cols() == 3 && F1.cols() == 3,
                "metrics: positions must be #V×3 and faces #F×3");
  DRAGD3D_CHECK(V0.rows() == V1.rows(), "metrics: the vertex counts differ: the input has {} vertices, the result {}",
                V0.rows(), V1.rows());
  DRAGD3D_CHECK(F0.rows() == F1.rows(), "metrics: the face counts differ: the input has {} faces, the result {}",
                F0.rows(), F1.rows());
  DRAGD3D_CHECK(V0.rows() > 0 && F0.rows() > 0, "metrics: the input mesh is empty");
  const Eigen::Index nv = V0.rows(), nf = F0.rows();
  for (Eigen::Index f = 0; f < nf; ++f) {
    DRAGD3D_CHECK(F0.row(f) == F1.row(f),
                  "metrics: the result's face {} is ({}, {}, {}), the input's ({}, {}, {}): the meshes must share "
                  "their faces",
                  f, F1(f, 0), F1(f, 1), F1(f, 2), F0(f, 0), F0(f, 1), F0(f, 2));
    for (int k = 0; k < 3; ++k)
      DRAGD3D_CHECK(F0(f, k) >= 0 && F0(f, k) < nv, "metrics: F({}, {}) = {} is out of range (the mesh has {} vertices)",
                    f, k, F0(f, k), nv);
  }
  for (Eigen::Index v = 0; v < nv; ++v) {
    DRAGD3D_CHECK(V0.row(v).allFinite(), "metrics: the input's vertex {} is not finite", v);
    DRAGD3D_CHECK(V1.row(v).allFinite(), "metrics: the result's vertex {} is not finite", v);
  }
  const std::vector<int> region = face_list(options.region_faces, nf, "region_faces");
  const std::vector<int> rigid = face_list(options.rigid_faces, nf, "rigid_faces");

  EditMetrics m;
  m.num_vertices = static_cast<int>(nv);
  m.num_faces = static_cast<int>(nf);
  m.region_faces = region.empty() ? static_cast<int>(nf) : static_cast<int>(region.size());
  m.rigid_faces = static_cast<int>(rigid.size());
  m.diagonal = bounding_box_diagonal(V0);

  // Handle error.
  m.handles = static_cast<int>(options.handles.size());
  if (!options.handles.empty()) {
    double max_err = 0, sum = 0;
    for (size_t k = 0; k < options.handles.size(); ++k) {
      const MetricsHandle& h = options.handles[k];
      DRAGD3D_CHECK(h.target.allFinite(), "metrics: handles[{}].target is not finite", k);
      Eigen::Vector3d p;
      if (h.vertex >= 0) {
        DRAGD3D_CHECK(h.vertex < nv, "metrics: handles[{}].vertex = {} is out of range (the mesh has {} vertices)", k,
                      h.vertex, nv);
        p = row3(V1, h.vertex);
      } else {
        DRAGD3D_CHECK(h.face >= 0 && h.face < nf, "metrics: handles[{}].face = {} is out of range (the mesh has {} faces)",
                      k, h.face, nf);
        DRAGD3D_CHECK(h.barycentric.allFinite(), "metrics: handles[{}].barycentric is not finite", k);
        p.setZero();
        for (int c = 0; c < 3; ++c) p += h.barycentric[c] * row3(V1, F0(h.face, c));
      }
      const double e = (p - h.target).norm();
      max_err = std::max(max_err, e);
      sum += e;
    }
    const double mean = sum / static_cast<double>(options.handles.size());
    m.max_handle_error = max_err;
    m.mean_handle_error = mean;
    if (m.diagonal > 0) {
      m.max_handle_error_pct = 100.0 * max_err / m.diagonal;
      m.mean_handle_error_pct = 100.0 * mean / m.diagonal;
    }
  }

  // Flipped faces (unnormalised normals: the sign of the dot product is all that matters).
  for (Eigen::Index f = 0; f < nf; ++f) {
    const Eigen::Vector3d a0 = row3(V0, F0(f, 0)), a1 = row3(V1, F0(f, 0));
    const Eigen::Vector3d n0 = (row3(V0, F0(f, 1)) - a0).cross(row3(V0, F0(f, 2)) - a0);
    const Eigen::Vector3d n1 = (row3(V1, F0(f, 1)) - a1).cross(row3(V1, F0(f, 2)) - a1);
    if (n0.dot(n1) < 0) m.flipped.push_back(static_cast<int>(f));
  }
  m.flipped_faces = static_cast<int>(m.flipped.size());

  // Distortion over the region, and the rigid faces' deviation from an isometry.
  Eigen::VectorXd iso;
  const Eigen::MatrixXd sigma = deformation_singular_values(V0, V1, F0, &iso);
  std::vector<double> s1, s2, area, conformal;
  auto measure = [&](Eigen::Index f) {
    if (std::isnan(sigma(f, 0))) {
      ++m.degenerate_faces;
      return;
    }
    s1.push_back(sigma(f, 0));
    s2.push_back(sigma(f, 1));
    area.push_back(std::abs(sigma(f, 0) * sigma(f, 1) - 1.0));
    conformal.push_back(sigma(f, 1) > 0 ? sigma(f, 0) / sigma(f, 1) : std::numeric_limits<double>::infinity());
  };
  if (region.empty())
    for (Eigen::Index f = 0; f < nf; ++f) measure(f);
  else
    for (int f : region) measure(f);
  m.sigma_max = summarise(s1);
  m.sigma_min = summarise(s2);
  m.area_distortion = summarise(area);
  m.conformal_distortion = summarise(conformal);
  for (int f : rigid) {
    if (std::isnan(iso[f])) continue;
    if (!m.rigid_max_isometry_deviation || iso[f] > *m.rigid_max_isometry_deviation) {
      m.rigid_max_isometry_deviation = iso[f];
      m.rigid_worst_face = f;
    }
  }

  // Self-intersections before and after; "created" = pairs of the result not in the input.
  if (!options.self_intersections) {
    m.self_intersections_skipped = "not requested";
  } else {
    try {
      const auto before = self_intersecting_face_pairs(V0, F0);
      const auto after = self_intersecting_face_pairs(V1, F0);
      std::set_difference(after.begin(), after.end(), before.begin(), before.end(), std::back_inserter(m.created_pairs));
      m.self_intersections_before = static_cast<int>(before.size());
      m.self_intersections_after = static_cast<int>(after.size());
      m.self_intersections_created = static_cast<int>(m.created_pairs.size());
    } catch (const TopologyError& e) {
      m.self_intersections_skipped = e.what();  // a non-manifold mesh: the other metrics still hold
    }
  }

  // Volume, for closed meshes: every edge shared by exactly two faces.
  const EdgeTopology topo = edge_topology(F0);
  m.closed = topo.E.rows() > 0 &&
             std::all_of(topo.edge_faces.begin(), topo.edge_faces.end(), [](const std::vector<int>& fs) { return fs.size() == 2; });
  if (m.closed) {
    m.volume_before = signed_volume(V0, F0);
    m.volume_after = signed_volume(V1, F0);
    if (*m.volume_before != 0) m.volume_change = (*m.volume_after - *m.volume_before) / *m.volume_before;
  }

  // Displacement outside the region: vertices that are no corner of a region face.
  if (!region.empty()) {
    std::vector<char> in_region(static_cast<size_t>(nv), 0);
    for (int f : region)
      for (int k = 0; k < 3; ++k) in_region[static_cast<size_t>(F0(f, k))] = 1;
    for (Eigen::Index v = 0; v < nv; ++v) {
      if (in_region[static_cast<size_t>(v)]) continue;
      ++m.outside_vertices;
      if (V0.row(v) != V1.row(v)) ++m.outside_moved;
      const double d = (V1.row(v) - V0.row(v)).norm();
      if (d > m.max_outside_displacement) {
        m.max_outside_displacement = d;
        m.max_outside_vertex = static_cast<int>(v);
      }
    }
  }
  return m;
}

nlohmann::json EditMetrics::to_json() const {
  json j;
  j["vertices"] = num_vertices;
  j["faces"] = num_faces;
  j["region_faces"] = region_faces;
  j["rigid_faces"] = rigid_faces;
  j["diagonal"] = number(diagonal);
  j["handle_error"] = handles == 0 ? json(nullptr)
                                   : json{{"handles", handles},
                                          {"max", number(max_handle_error)},
                                          {"mean", number(mean_handle_error)},
                                          {"max_pct", number(max_handle_error_pct)},
                                          {"mean_pct", number(mean_handle_error_pct)}};
  j["flipped_faces"] = {{"count", flipped_faces}, {"faces", flipped}};
  j["distortion"] = {{"measured_faces", region_faces - degenerate_faces},
                     {"degenerate_faces", degenerate_faces},
                     {"sigma_max", summary_json(sigma_max)},
                     {"sigma_min", summary_json(sigma_min)},
                     {"area", summary_json(area_distortion)},
                     {"conformal", summary_json(conformal_distortion)}};
  j["rigid"] = {{"faces", rigid_faces},
                {"max_isometry_deviation", number(rigid_max_isometry_deviation)},
                {"worst_face", rigid_worst_face >= 0 ? json(rigid_worst_face) : json(nullptr)}};
  json pairs = json::array();
  for (const auto& p : created_pairs) pairs.push_back({p[0], p[1]});
  j["self_intersections"] = {{"before", number(self_intersections_before)},
                             {"after", number(self_intersections_after)},
                             {"created", number(self_intersections_created)},
                             {"created_pairs", pairs},
                             {"skipped", self_intersections_skipped.empty() ? json(nullptr) : json(self_intersections_skipped)}};
  j["volume"] = {{"closed", closed},
                 {"before", number(volume_before)},
                 {"after", number(volume_after)},
                 {"change", number(volume_change)}};
  j["outside_region"] = {{"vertices", outside_vertices},
                         {"moved", outside_moved},
                         {"max_displacement", number(max_outside_displacement)},
                         {"vertex", max_outside_vertex >= 0 ? json(max_outside_vertex) : json(nullptr)}};
  return j;
}

}  // namespace dragd3d
