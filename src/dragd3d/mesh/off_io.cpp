#include "dragd3d/mesh/off_io.h"

#include <limits>

#include "dragd3d/core/atomic_file.h"
#include "dragd3d/core/check.h"
#include "dragd3d/mesh/mesh_io.h"
#include "dragd3d/mesh/text_util.h"

namespace dragd3d {

namespace fs = std::filesystem;

Mesh read_off(const fs::path& path) {
  const std::string bytes = mesh_detail::read_file_bytes(path);
  const std::string p = path.string();
  DRAGD3D_CHECK_AS(IoError, !bytes.empty(), "{}: empty file", p);
  const size_t nul = bytes.find('\0');
  DRAGD3D_CHECK_AS(IoError, nul == std::string::npos,
                   "{}: binary data at byte {}; not a text OFF file", p, nul);

  struct Line {
    size_t no;
    std::string_view text;
  };
  std::vector<Line> lines;
  mesh_detail::for_each_line(bytes, [&](size_t no, std::string_view l) {
    const size_t h = l.find('#');
    if (h != std::string_view::npos) l = l.substr(0, h);
    if (l.find_first_not_of(" \t") != std::string_view::npos) lines.push_back({no, l});
  });
  DRAGD3D_CHECK_AS(IoError, !lines.empty(), "{}: no data (only comments or blank lines)", p);

  std::vector<std::string_view> tok;
  mesh_detail::split_ws(lines[0].text, tok);
  const std::string_view key = tok[0];
  DRAGD3D_CHECK_AS(IoError, key.size() >= 3 && key.substr(key.size() - 3) == "OFF",
                   "{}: not an OFF file (first keyword '{}', expected OFF, COFF, NOFF or CNOFF)", p,
                   std::string(key.substr(0, 16)));
  const std::string_view prefix = key.substr(0, key.size() - 3);
  bool st = false, colour = false, normal = false;
  {
    std::string_view q = prefix;
    if (q.rfind("ST", 0) == 0) { st = true; q.remove_prefix(2); }
    if (!q.empty() && q[0] == 'C') { colour = true; q.remove_prefix(1); }
    if (!q.empty() && q[0] == 'N') { normal = true; q.remove_prefix(1); }
    DRAGD3D_CHECK_AS(IoError, q.empty(), "{}: OFF variant '{}' is not supported (4OFF/nOFF)", p,
                     std::string(key.substr(0, 16)));
  }
  size_t li = 0;
  std::vector<std::string_view> counts(tok.begin() + 1, tok.end());
  if (counts.empty()) {
    DRAGD3D_CHECK_AS(IoError, lines.size() > 1, "{}: missing the vertex/face counts line", p);
    li = 1;
    mesh_detail::split_ws(lines[1].text, tok);
    counts.assign(tok.begin(), tok.end());
  }
  long long nv = -1, nf = -1, ne = 0;
  DRAGD3D_CHECK_AS(IoError,
                   (counts.size() == 2 || counts.size() == 3) && mesh_detail::parse_long(counts[0], nv) &&
                       mesh_detail::parse_long(counts[1], nf) &&
                       (counts.size() == 2 || mesh_detail::parse_long(counts[2], ne)) && nv >= 0 &&
                       nf >= 0,
                   "{}:{}: expected 'VERTICES FACES [EDGES]' counts", p, lines[li].no);
  const size_t data_lines = lines.size() - li - 1;
  DRAGD3D_CHECK_AS(IoError, static_cast<unsigned long long>(nv) + static_cast<unsigned long long>(nf) <= data_lines,
                   "{}: header declares {} vertices and {} faces, but the file has only {} data "
                   "lines (truncated?)",
                   p, nv, nf, data_lines);
  ++li;

  Mesh mesh;
  const int n = static_cast<int>(nv);
  mesh.V.resize(n, 3);
  if (normal) mesh.N.resize(n, 3);
  if (st) mesh.UV.resize(n, 2);
  std::vector<double> num;
  auto numbers = [&](const Line& l) {
    mesh_detail::split_ws(l.text, tok);
    num.resize(tok.size());
    for (size_t k = 0; k < tok.size(); ++k)
      DRAGD3D_CHECK_AS(IoError, mesh_detail::parse_double(tok[k], num[k]), "{}:{}: '{}' is not a number",
                       p, l.no, std::string(tok[k].substr(0, 32)));
  };
  std::vector<double> colours;
  bool ints = false;
  for (int i = 0; i < n; ++i) {
    const Line& l = lines[li++];
    numbers(l);
    const size_t want = 3 + (normal ? 3 : 0);
    DRAGD3D_CHECK_AS(IoError, num.size() >= want + (colour ? 3 : 0) + (st ? 2 : 0),
                     "{}:{}: vertex {} has {} numbers, expected at least {}", p, l.no, i, num.size(),
                     want + (colour ? 3 : 0) + (st ? 2 : 0));
    mesh.V.row(i) << num[0], num[1], num[2];
    if (normal) mesh.N.row(i) << num[3], num[4], num[5];
    size_t k = want;
    if (colour) {
      for (int c = 0; c < 3; ++c) {
        colours.push_back(num[k + static_cast<size_t>(c)]);
        ints |= num[k + static_cast<size_t>(c)] > 1.0;
      }
      k += (num.size() - k >= 4 + (st ? 2u : 0u)) ? 4 : 3;
    }
    if (st) mesh.UV.row(i) << num[k], num[k + 1];
  }
  if (colour) {
    mesh.C = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>>(colours.data(), n, 3);
    if (ints) mesh.C /= 255.0;
  }
  std::vector<int> F;
  for (long long f = 0; f < nf; ++f) {
    const Line& l = lines[li++];
    mesh_detail::split_ws(l.text, tok);
    long long k = 0;
    DRAGD3D_CHECK_AS(IoError, mesh_detail::parse_long(tok[0], k) && k >= 3 && k <= 1000000 &&
                                  static_cast<size_t>(k) < tok.size() + 0,
                     "{}:{}: face {}: expected a corner count >= 3 followed by that many vertex "
                     "indices",
                     p, l.no, f);
    std::vector<int> poly(static_cast<size_t>(k));
    for (long long j = 0; j < k; ++j) {
      long long v = -1;
      DRAGD3D_CHECK_AS(IoError, mesh_detail::parse_long(tok[static_cast<size_t>(j + 1)], v),
                       "{}:{}: face {}: '{}' is not a vertex index", p, l.no, f,
                       std::string(tok[static_cast<size_t>(j + 1)].substr(0, 32)));
      DRAGD3D_CHECK_AS(IoError, v >= 0 && v < nv, "{}:{}: face {} refers to vertex {} (the file has {} vertices)",
                       p, l.no, f, v, nv);
      poly[static_cast<size_t>(j)] = static_cast<int>(v);
    }
    mesh.polygon_sizes.push_back(static_cast<int>(k));
    for (size_t j = 1; j + 1 < poly.size(); ++j) {
      F.push_back(poly[0]);
      F.push_back(poly[j]);
      F.push_back(poly[j + 1]);
    }
  }
  const int nt = static_cast<int>(F.size() / 3);
  mesh.F = Eigen::Map<const Eigen::Matrix<int, Eigen::Dynamic, 3, Eigen::RowMajor>>(F.data(), nt, 3);
  mesh.face_polygon.resize(nt);
  for (int t = 0, poly = 0; poly < static_cast<int>(mesh.polygon_sizes.size()); ++poly)
    for (int j = 0; j < mesh.polygon_sizes[static_cast<size_t>(poly)] - 2; ++j) mesh.face_polygon[t++] = poly;
  if (normal) mesh.FN = mesh.F;
  if (st) mesh.FUV = mesh.F;
  mesh.source_path = path;
  mesh.source_format = MeshFormat::Off;
  return mesh;
}

void write_off(const Mesh& mesh, const fs::path& path) {
  check_mesh_arrays(mesh, "write_off");
  check_not_source(mesh, path);
  const int nv = mesh.num_vertices(), nf = mesh.num_faces();
  const bool colours = mesh.C.rows() == nv && nv > 0;
  const bool normals = mesh.N.rows() == nv && mesh.FN.rows() == nf && nf > 0 && mesh.FN == mesh.F;
  std::string s;
  s.reserve(static_cast<size_t>(nv) * 40 + static_cast<size_t>(nf) * 20);
  s += colours ? (normals ? "CNOFF\n" : "COFF\n") : (normals ? "NOFF\n" : "OFF\n");
  s += fmt::format("{} {} 0\n", nv, nf);
  for (int i = 0; i < nv; ++i) {
    mesh_detail::append_doubles(s, {mesh.V(i, 0), mesh.V(i, 1), mesh.V(i, 2)});
    if (normals) mesh_detail::append_doubles(s, {mesh.N(i, 0), mesh.N(i, 1), mesh.N(i, 2)});
    if (colours) mesh_detail::append_doubles(s, {mesh.C(i, 0), mesh.C(i, 1), mesh.C(i, 2), 1.0});
    s += '\n';
  }
  for (int f = 0; f < nf; ++f) s += fmt::format("3 {} {} {}\n", mesh.F(f, 0), mesh.F(f, 1), mesh.F(f, 2));
  write_text_atomic(path, s);
}

}  // namespace dragd3d
