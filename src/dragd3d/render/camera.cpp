#include "dragd3d/render/camera.h"

#include <algorithm>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <cmath>
#include <limits>
#include <sstream>

#include "dragd3d/core/check.h"

namespace dragd3d {

namespace {
constexpr double kPi = 3.14159265358979323846;
double rad(double deg) { return deg * kPi / 180.0; }
}  // namespace

Eigen::Vector3d Camera::eye() const {
  const double e = rad(elevation_deg), a = rad(azimuth_deg);
  return distance * Eigen::Vector3d(std::cos(e) * std::sin(a), std::sin(e), std::cos(e) * std::cos(a));
}

Eigen::Matrix4d Camera::view() const {
  const Eigen::Vector3d eye_pos = eye();
  const Eigen::Vector3d f = (-eye_pos).normalized();
  Eigen::Vector3d s = f.cross(up);
  DRAGD3D_CHECK(s.norm() > 1e-12, "camera: view direction is parallel to the up vector (elevation {} deg)",
                elevation_deg);
  s.normalize();
  const Eigen::Vector3d u = s.cross(f);
  Eigen::Matrix4d M = Eigen::Matrix4d::Identity();
  M.block<1, 3>(0, 0) = s.transpose();
  M.block<1, 3>(1, 0) = u.transpose();
  M.block<1, 3>(2, 0) = -f.transpose();
  M(0, 3) = -s.dot(eye_pos);
  M(1, 3) = -u.dot(eye_pos);
  M(2, 3) = f.dot(eye_pos);
  return M;
}

Eigen::Matrix4d Camera::projection() const {
  DRAGD3D_CHECK(width > 0 && height > 0, "camera: image size must be positive, got {}x{}", width, height);
  DRAGD3D_CHECK(fov_deg > 0 && fov_deg < 180, "camera: fov_deg must be in (0, 180), got {}", fov_deg);
  DRAGD3D_CHECK(near > 0 && far > near, "camera: need 0 < near < far, got near {} far {}", near, far);
  const double f = 1.0 / std::tan(rad(fov_deg) / 2.0);
  const double aspect = static_cast<double>(width) / height;
  Eigen::Matrix4d P = Eigen::Matrix4d::Zero();
  P(0, 0) = f / aspect;
  P(1, 1) = f;
  P(2, 2) = (far + near) / (near - far);
  P(2, 3) = 2.0 * far * near / (near - far);
  P(3, 2) = -1.0;
  P(0, 2) = -shift_x;  // NDC x += shift_x (x_clip / w_clip with w_clip = −z)
  P(1, 2) = -shift_y;
  return P;
}

Eigen::Matrix4d Camera::view_projection() const { return projection() * view(); }

Eigen::Vector3d unproject_ndc(const Camera& camera, double ndc_x, double ndc_y, double ndc_z) {
  const Eigen::Vector4d p = camera.view_projection().inverse() * Eigen::Vector4d(ndc_x, ndc_y, ndc_z, 1.0);
  return p.head<3>() / p(3);
}

Eigen::Vector3d project_to_ndc(const Camera& camera, const Eigen::Vector3d& point) {
  const Eigen::Vector4d c = camera.view_projection() * point.homogeneous();
  return c.head<3>() / c(3);
}

Eigen::Vector2d project_to_pixel(const Camera& camera, const Eigen::Vector3d& point) {
  const Eigen::Vector3d n = project_to_ndc(camera, point);
  return {(n.x() + 1.0) * 0.5 * camera.width, (n.y() + 1.0) * 0.5 * camera.height};
}

SurfacePick pick_surface_point_ndc(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, const Camera& camera,
                                   double ndc_x, double ndc_y) {
  DRAGD3D_CHECK(V.cols() == 3 && F.cols() == 3, "pick_surface_point: V must be #V×3 and F #F×3, got {}x{} and {}x{}",
                V.rows(), V.cols(), F.rows(), F.cols());
  const Eigen::Vector3d origin = camera.eye();
  const Eigen::Vector3d dir = (unproject_ndc(camera, ndc_x, ndc_y, 1.0) - origin).normalized();
  SurfacePick best;
  double best_t = std::numeric_limits<double>::infinity();
  for (int f = 0; f < F.rows(); ++f) {
    for (int k = 0; k < 3; ++k)
      DRAGD3D_CHECK(F(f, k) >= 0 && F(f, k) < V.rows(), "pick_surface_point: F({}, {}) = {} is out of range ({} vertices)",
                    f, k, F(f, k), V.rows());
    // Möller–Trumbore, two-sided.
    const Eigen::Vector3d a = V.row(F(f, 0)), b = V.row(F(f, 1)), c = V.row(F(f, 2));
    const Eigen::Vector3d e1 = b - a, e2 = c - a;
    const Eigen::Vector3d p = dir.cross(e2);
    const double det = e1.dot(p);
    if (std::abs(det) < 1e-300) continue;
    const double inv = 1.0 / det;
    const Eigen::Vector3d s = origin - a;
    const double u = s.dot(p) * inv;
    if (u < 0.0 || u > 1.0) continue;
    const Eigen::Vector3d q = s.cross(e1);
    const double v = dir.dot(q) * inv;
    if (v < 0.0 || u + v > 1.0) continue;
    const double t = e2.dot(q) * inv;
    if (t <= 0.0 || t >= best_t) continue;
    best_t = t;
    best.face = f;
    best.barycentric = Eigen::Vector3d(1.0 - u - v, u, v);
  }
  if (best.face >= 0) {
    best.point = origin + best_t * dir;
    best.ndc_depth = project_to_ndc(camera, best.point).z();
  }
  return best;
}

SurfacePick pick_surface_point(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, const Camera& camera, int x,
                               int y) {
  DRAGD3D_CHECK(x >= 0 && x < camera.width && y >= 0 && y < camera.height,
                "pick_surface_point: pixel ({}, {}) is outside the {}x{} image", x, y, camera.width, camera.height);
  return pick_surface_point_ndc(V, F, camera, (x + 0.5) / camera.width * 2.0 - 1.0,
                                (y + 0.5) / camera.height * 2.0 - 1.0);
}

RandomViewSampler::RandomViewSampler(std::uint64_t seed, RandomViewOptions options)
    : rng_(seed), options_(options) {}

double RandomViewSampler::uniform01() { return static_cast<double>(rng_() >> 11) * 0x1.0p-53; }

Camera RandomViewSampler::next() {
  Camera c;
  c.azimuth_deg = options_.azimuth_min_deg + (options_.azimuth_max_deg - options_.azimuth_min_deg) * uniform01();
  const double u = uniform01();
  c.elevation_deg = options_.elevation_scale_deg * (1.0 - std::pow(1.0 - u, 1.0 / options_.elevation_beta));
  c.distance = options_.distance_min + (options_.distance_max - options_.distance_min) * uniform01();
  c.fov_deg = options_.fov_deg;
  c.width = c.height = options_.resolution;
  return c;
}

std::vector<Camera> RandomViewSampler::sample(int count) {
  DRAGD3D_CHECK(count >= 0, "RandomViewSampler::sample: count must be >= 0, got {}", count);
  std::vector<Camera> out;
  out.reserve(count);
  for (int i = 0; i < count; ++i) out.push_back(next());
  return out;
}

Camera canonical_view(const std::string& name, int resolution) {
  DRAGD3D_CHECK(resolution > 0, "canonical_view: resolution must be positive, got {}", resolution);
  Camera c;
  c.width = c.height = resolution;
  if (name == "front") {
    c.azimuth_deg = 0;
  } else if (name == "side") {
    c.azimuth_deg = 90;
  } else if (name == "back") {
    c.azimuth_deg = -180;
  } else if (name == "top") {
    c.elevation_deg = 89;
  } else {
    throw InvalidInput(fmt::format("view '{}' is not one of front, side, back, top", name));
  }
  return c;
}

std::vector<Camera> frame_views(std::vector<Camera> cameras, const std::vector<Eigen::MatrixXd>& point_sets,
                                double fill) {
  DRAGD3D_CHECK(fill > 0 && fill <= 1, "frame_views: fill = {} must be in (0, 1]", fill);
  // At most ~20k points (every k-th of each set): the extent, not the detail, matters.
  size_t total = 0;
  for (const Eigen::MatrixXd& P : point_sets) total += static_cast<size_t>(P.rows());
  DRAGD3D_CHECK(total > 0, "frame_views: no points to frame");
  const Eigen::Index stride = static_cast<Eigen::Index>(std::max<size_t>(1, total / 20000));
  std::vector<Eigen::Vector3d> pts;
  for (const Eigen::MatrixXd& P : point_sets)
    for (Eigen::Index i = 0; i < P.rows(); i += stride) pts.push_back(P.row(i).transpose());
  for (Camera& c : cameras) {
    // The eye's direction is fixed; the distance d is found by bisection on the extent, which
    // falls as d grows once every point is in front of the near plane.
    c.distance = 1;
    const Eigen::Vector3d dir = c.eye();
    double reach = -1e300, back = -1e300;  // how far the points come towards the eye, and away
    for (const Eigen::Vector3d& p : pts) reach = std::max(reach, p.dot(dir)), back = std::max(back, -p.dot(dir));
    // The near plane moves in with the camera (never past half the gap to the nearest point), so
    // an elongated object seen end-on can still fill the tile; the principal point is shifted so
    // the picture is centred (perspective makes it lopsided otherwise).
    const double near0 = c.near;
    c.shift_x = c.shift_y = 0;
    Eigen::Vector2d centre(0, 0);
    auto place = [&](double d) {
      c.distance = d;
      c.near = std::min(near0, std::max(0.5 * (d - reach), 1e-4));
    };
    // Half the longer side of the points' NDC bounding box at distance d; its centre in `centre`.
    auto extent = [&](double d) {
      place(d);
      const Eigen::Matrix4d vp = c.view_projection();
      Eigen::Vector2d bmin(1e300, 1e300), bmax(-1e300, -1e300);
      for (const Eigen::Vector3d& p : pts) {
        const Eigen::Vector4d q = vp * Eigen::Vector4d(p[0], p[1], p[2], 1.0);
        const Eigen::Vector2d n(q[0] / q[3], q[1] / q[3]);
        bmin = bmin.cwiseMin(n), bmax = bmax.cwiseMax(n);
      }
      centre = 0.5 * (bmin + bmax);
      return 0.5 * (bmax - bmin).maxCoeff();
    };
    double lo = std::max(reach + 1e-3, 1e-3), hi = std::max(lo * 2, 4.0);
    while (extent(hi) > fill && hi < 1e6) hi *= 2;
    for (int k = 0; k < 48; ++k) {
      const double mid = 0.5 * (lo + hi);
      (extent(mid) > fill ? lo : hi) = mid;
    }
    extent(hi);
    c.shift_x = -centre.x();
    c.shift_y = -centre.y();
    place(hi);
    c.far = std::max(c.far, hi + back + 1);
  }
  return cameras;
}

std::vector<Camera> canonical_views(const std::string& names, int resolution) {
  std::vector<Camera> out;
  std::stringstream ss(names);
  std::string item;
  while (std::getline(ss, item, ','))
    if (!item.empty()) out.push_back(canonical_view(item, resolution));
  DRAGD3D_CHECK(!out.empty(), "views: '{}' names no view (expected e.g. front,side,back,top)", names);
  return out;
}

std::vector<Camera> turntable_views(int count, int resolution, double elevation_deg, double distance) {
  DRAGD3D_CHECK(count > 0, "turntable: view count must be positive, got {}", count);
  std::vector<Camera> out;
  for (int i = 0; i < count; ++i) {
    Camera c;
    c.width = c.height = resolution;
    c.elevation_deg = elevation_deg;
    c.distance = distance;
    double a = 360.0 * i / count;
    if (a >= 180.0) a -= 360.0;
    c.azimuth_deg = a;
    out.push_back(c);
  }
  return out;
}

Normalisation bounding_box_normalisation(const Eigen::MatrixXd& V) {
  DRAGD3D_CHECK(V.rows() > 0 && V.cols() == 3, "normalisation: V must be a non-empty #V×3 matrix");
  const Eigen::Vector3d lo = V.colwise().minCoeff(), hi = V.colwise().maxCoeff();
  const double side = (hi - lo).maxCoeff();
  DRAGD3D_CHECK(side > 0, "normalisation: all vertices coincide, the bounding box is empty");
  return {0.5 * (lo + hi), 2.0 / side};
}

Eigen::MatrixXd apply_normalisation(const Eigen::MatrixXd& V, const Normalisation& n) {
  return (V.rowwise() - n.center.transpose()) * n.scale;
}

}  // namespace dragd3d
