#include "dragd3d/deform/rotation6d.h"

#include <Eigen/Geometry>

namespace dragd3d {

namespace {
struct Frame {
  Eigen::Vector3d x, y, z, w;  // w = x × b before normalisation
  double na, nw;               // |a|, |w|
};

Frame frame_from_6d(const double* r6) {
  Frame f;
  const Eigen::Vector3d a(r6[0], r6[1], r6[2]);
  const Eigen::Vector3d b(r6[3], r6[4], r6[5]);
  f.na = a.norm();
  f.x = a / f.na;
  f.w = f.x.cross(b);
  f.nw = f.w.norm();
  f.z = f.w / f.nw;
  f.y = f.z.cross(f.x);
  return f;
}
}  // namespace

Eigen::Matrix3d rotation_from_6d(const double* r6) {
  const Frame f = frame_from_6d(r6);
  Eigen::Matrix3d R;
  R.col(0) = f.x;
  R.col(1) = f.y;
  R.col(2) = f.z;
  return R;
}

namespace {
// The reverse mode of the construction, from the forward's x, z, |a|, |w|.
void frame_backward(const Eigen::Vector3d& x, const Eigen::Vector3d& z, double na, double nw, const double* r6,
                    const Eigen::Matrix3d& G, double* g6) {
  const Eigen::Vector3d b(r6[3], r6[4], r6[5]);
  const Eigen::Vector3d gy = G.col(1);
  // y = z × x:  dℓ = dz·(x × g_y) + dx·(g_y × z)
  Eigen::Vector3d gz = G.col(2) + x.cross(gy);
  Eigen::Vector3d gx = G.col(0) + gy.cross(z);
  // z = w/|w|
  const Eigen::Vector3d gw = (gz - z * z.dot(gz)) / nw;
  // w = x × b:  dℓ = dx·(b × g_w) + db·(g_w × x)
  gx += b.cross(gw);
  const Eigen::Vector3d gb = gw.cross(x);
  // x = a/|a|
  const Eigen::Vector3d ga = (gx - x * x.dot(gx)) / na;
  for (int k = 0; k < 3; ++k) {
    g6[k] = ga[k];
    g6[3 + k] = gb[k];
  }
}
}  // namespace

void rotation_from_6d_backward(const double* r6, const Eigen::Matrix3d& G, double* g6) {
  const Frame f = frame_from_6d(r6);
  frame_backward(f.x, f.z, f.na, f.nw, r6, G, g6);
}

Eigen::Matrix3d rotation_from_6d(const double* r6, double* cache) {
  const Frame f = frame_from_6d(r6);
  Eigen::Matrix3d R;
  R.col(0) = f.x;
  R.col(1) = f.y;
  R.col(2) = f.z;
  Eigen::Map<Eigen::Matrix3d> C(cache);
  C = R;
  cache[9] = f.na;
  cache[10] = f.nw;
  return R;
}

void rotation_from_6d_backward_cached(const double* r6, const double* cache, const Eigen::Matrix3d& G, double* g6) {
  const Eigen::Vector3d x(cache[0], cache[1], cache[2]);
  const Eigen::Vector3d z(cache[6], cache[7], cache[8]);
  frame_backward(x, z, cache[9], cache[10], r6, G, g6);
}

Eigen::Matrix3d stretch_from_6d(const double* s) {
  Eigen::Matrix3d S;
  S << s[0], s[1], s[2],  //
      s[1], s[3], s[4],   //
      s[2], s[4], s[5];
  return S;
}

void stretch_from_6d_backward(const Eigen::Matrix3d& G, double* g6) {
  g6[0] = G(0, 0);
  g6[1] = G(0, 1) + G(1, 0);
  g6[2] = G(0, 2) + G(2, 0);
  g6[3] = G(1, 1);
  g6[4] = G(1, 2) + G(2, 1);
  g6[5] = G(2, 2);
}

}  // namespace dragd3d
