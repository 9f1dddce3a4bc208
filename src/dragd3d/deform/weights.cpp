#include "dragd3d/deform/weights.h"

#include <algorithm>
#include <unordered_map>

#include "dragd3d/core/check.h"

namespace dragd3d {

DeformMode parse_deform_mode(const std::string& name, const std::string& field) {
  if (name == "default") return DeformMode::Default;
  if (name == "stretch") return DeformMode::Stretch;
  if (name == "rotation") return DeformMode::Rotation;
  throw InvalidInput(
      fmt::format("{} = \"{}\": expected \"default\", \"stretch\" or \"rotation\"", field, name));
}

std::string to_string(DeformMode mode) {
  switch (mode) {
    case DeformMode::Stretch: return "stretch";
    case DeformMode::Rotation: return "rotation";
    default: return "default";
  }
}

RegWeights mode_weights(DeformMode mode) {
  switch (mode) {
    case DeformMode::Stretch: return {100, 1, 0, 100};
    case DeformMode::Rotation: return {5, 100, 100, 0};
    default: return {0.6, 0.12, 0, 0};
  }
}

int FaceWeights::num_rigid() const {
  return static_cast<int>(std::count(rigid.begin(), rigid.end(), char(1)));
}

FaceWeights face_weights(const WeightSettings& s, const std::vector<int>& roi_faces,
                         const std::vector<int>& rigid_faces) {
  RegWeights g = mode_weights(s.mode);
  if (s.a) g.a = *s.a;
  if (s.b) g.b = *s.b;
  if (s.c) g.c = *s.c;
  if (s.d) g.d = *s.d;
  const int m = static_cast<int>(roi_faces.size());
  FaceWeights w;
  w.a = Eigen::VectorXd::Constant(m, g.a);
  w.b = Eigen::VectorXd::Constant(m, g.b);
  w.c = Eigen::VectorXd::Constant(m, g.c);
  w.d = Eigen::VectorXd::Constant(m, g.d);
  w.rigid.assign(m, 0);
  std::unordered_map<int, int> local;
  local.reserve(roi_faces.size() * 2);
  for (int i = 0; i < m; ++i) local.emplace(roi_faces[i], i);
  for (const auto& o : s.overrides) {
    for (int f : o.faces) {
      const auto it = local.find(f);
      if (it == local.end()) continue;
      if (o.a) w.a[it->second] = *o.a;
      if (o.b) w.b[it->second] = *o.b;
      if (o.c) w.c[it->second] = *o.c;
      if (o.d) w.d[it->second] = *o.d;
    }
  }
  for (int f : rigid_faces) {
    const auto it = local.find(f);
    if (it == local.end() || w.rigid[it->second]) continue;
    w.rigid[it->second] = 1;
    w.b[it->second] += s.rigid_b;
  }
  w.rigid_c = s.rigid_c;
  return w;
}

}  // namespace dragd3d
