// Small helpers shared by the render tests: a minimal OBJ reader (v/f only, fan-triangulated in
// file order, as the mesh reader does) so the render tests do not depend on mesh I/O, and the
// chair case paths.
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace dragd3d::test {

inline void read_obj_vf(const std::filesystem::path& path, Eigen::MatrixXd& V, Eigen::MatrixXi& F) {
  std::ifstream in(path);
  std::vector<Eigen::Vector3d> vs;
  std::vector<Eigen::Vector3i> fs;
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream ls(line);
    std::string tag;
    ls >> tag;
    if (tag == "v") {
      Eigen::Vector3d p;
      ls >> p.x() >> p.y() >> p.z();
      vs.push_back(p);
    } else if (tag == "f") {
      std::vector<int> idx;
      std::string tok;
      while (ls >> tok) {
        int i = std::stoi(tok.substr(0, tok.find('/')));
        idx.push_back(i < 0 ? static_cast<int>(vs.size()) + i : i - 1);
      }
      for (size_t k = 1; k + 1 < idx.size(); ++k) fs.emplace_back(idx[0], idx[k], idx[k + 1]);
    }
  }
  V.resize(static_cast<Eigen::Index>(vs.size()), 3);
  F.resize(static_cast<Eigen::Index>(fs.size()), 3);
  for (size_t i = 0; i < vs.size(); ++i) V.row(static_cast<Eigen::Index>(i)) = vs[i].transpose();
  for (size_t i = 0; i < fs.size(); ++i) F.row(static_cast<Eigen::Index>(i)) = fs[i].transpose();
}

}  // namespace dragd3d::test
