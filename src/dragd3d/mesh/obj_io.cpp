#include "dragd3d/mesh/obj_io.h"

#include <tiny_obj_loader.h>

#include <algorithm>
#include <charconv>
#include <cctype>
#include <fstream>
#include <map>
#include <sstream>

#include "dragd3d/core/atomic_file.h"
#include "dragd3d/core/check.h"
#include "dragd3d/core/log.h"
#include "dragd3d/mesh/mesh_io.h"
#include "dragd3d/mesh/text_util.h"

namespace dragd3d {

namespace fs = std::filesystem;
using mesh_detail::format_double;
using mesh_detail::parse_double;
using mesh_detail::split_ws;

namespace {

std::string trim(std::string_view s) {
  const size_t b = s.find_first_not_of(" \t");
  if (b == std::string_view::npos) return {};
  const size_t e = s.find_last_not_of(" \t");
  return std::string(s.substr(b, e - b + 1));
}

fs::path resolve_relative(const fs::path& folder, std::string name) {
  std::replace(name.begin(), name.end(), '\\', '/');
  fs::path p(name);
  fs::path out = (p.is_absolute() ? p : folder / p).lexically_normal();
  // Files made on Windows often name their textures in another case than the disk has them
  // ("SpiderTex.jpg" for spidertex.jpg): take the one entry of the folder that matches ignoring case.
  std::error_code ec;
  if (!fs::exists(out, ec) && fs::is_directory(out.parent_path(), ec)) {
    const auto lower = [](std::string t) {
      std::transform(t.begin(), t.end(), t.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
      return t;
    };
    const std::string want = lower(out.filename().string());
    fs::path match;
    int matches = 0;
    for (const auto& e : fs::directory_iterator(out.parent_path(), ec))
      if (lower(e.path().filename().string()) == want) match = e.path(), ++matches;
    if (matches == 1) out = match;
  }
  return out;
}

bool parse_vec3(const std::vector<std::string_view>& tok, Eigen::Vector3d& out) {
  if (tok.size() < 4) return false;
  for (int k = 0; k < 3; ++k)
    if (!parse_double(tok[k + 1], out[k])) return false;
  return true;
}

// Asks `check` about `name` as the file writes it, before resolve_relative looks into its folder,
// and again about the entry that lookup chose.
fs::path resolve_checked(const fs::path& folder, const std::string& name, const ReferenceCheck& check) {
  if (!check) return resolve_relative(folder, name);
  std::string slashed = name;
  std::replace(slashed.begin(), slashed.end(), '\\', '/');
  const fs::path p(slashed);
  check((p.is_absolute() ? p : folder / p).lexically_normal(), name);
  const fs::path out = resolve_relative(folder, name);
  check(out, name);
  return out;
}

/// Parses one MTL file into dragd3d materials (statements it does not interpret are kept).
std::vector<Material> parse_mtl(const fs::path& mtl_path, const std::string& text, const ReferenceCheck& check) {
  std::vector<Material> out;
  std::vector<std::string_view> tok;
  const fs::path folder = mtl_path.parent_path();
  mesh_detail::for_each_line(text, [&](size_t line_no, std::string_view line) {
    const std::string t = trim(line);
    if (t.empty() || t[0] == '#') return;
    split_ws(t, tok);
    const std::string_view key = tok[0];
    if (key == "newmtl") {
      Material m;
      m.name = tok.size() > 1 ? trim(std::string_view(t).substr(t.find(tok[1]))) : "";
      out.push_back(std::move(m));
      return;
    }
    DRAGD3D_CHECK_AS(IoError, !out.empty(), "{}:{}: '{}' before any newmtl", mtl_path.string(),
                     line_no, std::string(key));
    Material& m = out.back();
    Eigen::Vector3d c;
    if ((key == "Ka" || key == "Kd" || key == "Ks") && tok.size() == 4 && parse_vec3(tok, c)) {
      (key == "Ka" ? m.Ka : key == "Kd" ? m.Kd : m.Ks) = c;
    } else if (key == "Ns" && tok.size() == 2 && parse_double(tok[1], m.Ns)) {
    } else if (key == "d" && tok.size() == 2 && parse_double(tok[1], m.d)) {
    } else if (key == "illum" && tok.size() == 2) {
      long long v = 0;
      if (mesh_detail::parse_long(tok[1], v) && v >= 0 && v < 100)
        m.illum = static_cast<int>(v);
      else
        m.extra_lines.push_back(t);
    } else if (key == "map_Kd" && tok.size() >= 2 && tok[1][0] != '-') {
      // The file name may contain spaces: everything after the keyword.
      m.map_Kd = trim(std::string_view(t).substr(key.size()));
      m.map_Kd_path = resolve_checked(folder, m.map_Kd, check);
    } else {
      // Options on map_Kd (-s, -o, ...), Tr (whose meaning exporters disagree on), Ke, Ni,
      // other maps: kept verbatim, never reinterpreted.
      m.extra_lines.push_back(t);
    }
  });
  return out;
}

/// Feeds the MTL files tinyobjloader asks for through our parser, keeping tinyobjloader's
/// material ids equal to indices into `materials`.
class MtlReader : public tinyobj::MaterialReader {
 public:
  MtlReader(fs::path folder, std::vector<Material>& materials, std::string& first_lib, const ReferenceCheck& check)
      : folder_(std::move(folder)), materials_(materials), first_lib_(first_lib), check_(check) {}

  bool operator()(const std::string& name, std::vector<tinyobj::material_t>* tm,
                  std::map<std::string, int>* map, std::string* warn, std::string*) override {
    if (first_lib_.empty()) first_lib_ = name;
    const fs::path p = resolve_checked(folder_, name, check_);
    std::error_code ec;
    if (!fs::is_regular_file(p, ec)) {
      log::warn("{}: material library not found; faces using its materials get none",
                p.string());
      return false;
    }
    for (Material& m : parse_mtl(p, mesh_detail::read_file_bytes(p), check_)) {
      tinyobj::material_t t{};  // value-initialised: tinyobjloader leaves texture options uninitialised
      t.name = m.name;
      (*map)[m.name] = static_cast<int>(tm->size());
      tm->push_back(t);
      materials_.push_back(std::move(m));
    }
    (void)warn;
    return true;
  }

 private:
  fs::path folder_;
  std::vector<Material>& materials_;
  std::string& first_lib_;
  const ReferenceCheck& check_;
};

struct RawNumbers {
  std::vector<double> v, vt, vn, colour;
  size_t v_lines = 0, vt_lines = 0, vn_lines = 0, f_lines = 0;
  bool all_coloured = true;
};

/// Our own pass over the numbers (exact decimals, NaN kept) and the face corner counts.
RawNumbers scan_numbers(const fs::path& path, std::string_view text) {
  RawNumbers r;
  std::vector<std::string_view> tok;
  mesh_detail::for_each_line(text, [&](size_t line_no, std::string_view line) {
    const size_t hash = line.find('#');
    split_ws(hash == std::string_view::npos ? line : line.substr(0, hash), tok);
    if (tok.empty()) return;
    const std::string_view key = tok[0];
    auto number = [&](size_t k) {
      double x = 0.0;
      DRAGD3D_CHECK_AS(IoError, parse_double(tok[k], x), "{}:{}: '{}' is not a number",
                       path.string(), line_no, std::string(tok[k]));
      return x;
    };
    if (key == "v") {
      DRAGD3D_CHECK_AS(IoError, tok.size() >= 4, "{}:{}: vertex {} has {} coordinates, expected 3",
                       path.string(), line_no, r.v_lines, tok.size() - 1);
      for (size_t k = 1; k <= 3; ++k) r.v.push_back(number(k));
      if (tok.size() >= 7) {
        for (size_t k = 4; k <= 6; ++k) r.colour.push_back(number(k));
      } else {
        r.all_coloured = false;
      }
      ++r.v_lines;
    } else if (key == "vt") {
      DRAGD3D_CHECK_AS(IoError, tok.size() >= 2, "{}:{}: texture coordinate without numbers",
                       path.string(), line_no);
      r.vt.push_back(number(1));
      r.vt.push_back(tok.size() >= 3 ? number(2) : 0.0);
      ++r.vt_lines;
    } else if (key == "vn") {
      DRAGD3D_CHECK_AS(IoError, tok.size() >= 4, "{}:{}: normal has {} coordinates, expected 3",
                       path.string(), line_no, tok.size() - 1);
      for (size_t k = 1; k <= 3; ++k) r.vn.push_back(number(k));
      ++r.vn_lines;
    } else if (key == "f") {
      DRAGD3D_CHECK_AS(IoError, tok.size() >= 4, "{}:{}: face has {} corners, expected at least 3",
                       path.string(), line_no, tok.size() - 1);
      DRAGD3D_CHECK_AS(IoError, tok.size() - 1 <= 255,
                       "{}:{}: face has {} corners (at most 255 supported)", path.string(),
                       line_no, tok.size() - 1);
      // tinyobjloader's own message for an index 0 ("Failed parse `f' line(e.g. zero value for
      // face index. line 4.)") names neither the file nor the corner.
      for (size_t k = 1; k < tok.size(); ++k) {
        const std::string_view corner = tok[k];
        size_t start = 0;
        for (int part = 0; part < 3 && start <= corner.size(); ++part) {
          const size_t slash = std::min(corner.find('/', start), corner.size());
          const std::string_view field = corner.substr(start, slash - start);
          long long index = 1;
          const auto [end, ec] = std::from_chars(field.data(), field.data() + field.size(), index);
          DRAGD3D_CHECK_AS(IoError, field.empty() || ec != std::errc() || end != field.data() + field.size() || index != 0,
                           "{}:{}: face corner {} ('{}') has a {} index 0; OBJ indices start at 1 (negative ones "
                           "count back from the last line)",
                           path.string(), line_no, k, std::string(corner),
                           part == 0 ? "vertex" : part == 1 ? "texture coordinate" : "normal");
          start = slash + 1;
        }
      }
      ++r.f_lines;
    }
  });
  return r;
}

std::string first_line(const std::string& s) {
  const std::string t = trim(s.substr(0, s.find('\n')));
  return t.empty() ? std::string("parse error") : t;
}

}  // namespace

Mesh read_obj(const fs::path& path, const ReferenceCheck& check) {
  const std::string bytes = mesh_detail::read_file_bytes(path);
  DRAGD3D_CHECK_AS(IoError, !bytes.empty(), "{}: empty file", path.string());
  const size_t nul = bytes.find('\0');
  DRAGD3D_CHECK_AS(IoError, nul == std::string::npos,
                   "{}: binary data at byte {}; not a text OBJ file", path.string(), nul);
  const RawNumbers raw = scan_numbers(path, bytes);

  Mesh mesh;
  std::string first_lib;
  MtlReader mtl_reader(path.parent_path(), mesh.materials, first_lib, check);
  tinyobj::attrib_t attrib;
  std::vector<tinyobj::shape_t> shapes;
  std::vector<tinyobj::material_t> tmaterials;
  std::string warn, err;
  std::istringstream in(bytes);
  const bool ok = tinyobj::LoadObj(&attrib, &shapes, &tmaterials, &warn, &err, &in, &mtl_reader,
                                   /*triangulate=*/false, /*default_vcols_fallback=*/false);
  DRAGD3D_CHECK_AS(IoError, ok, "{}: {}", path.string(), first_line(err));
  DRAGD3D_CHECK_AS(IoError,
                   attrib.vertices.size() == 3 * raw.v_lines &&
                       attrib.texcoords.size() == 2 * raw.vt_lines &&
                       attrib.normals.size() == 3 * raw.vn_lines,
                   "{}: inconsistent vertex records (a `v`, `vt` or `vn` line tinyobjloader and "
                   "dragd3d read differently)",
                   path.string());
  DRAGD3D_CHECK_AS(IoError, raw.v_lines > 0, "{}: no vertices (`v` lines)", path.string());

  const int nv = static_cast<int>(raw.v_lines);
  const int nvt = static_cast<int>(raw.vt_lines);
  const int nvn = static_cast<int>(raw.vn_lines);
  mesh.V = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>>(
      raw.v.data(), nv, 3);
  if (nvt > 0)
    mesh.UV = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor>>(
        raw.vt.data(), nvt, 2);
  if (nvn > 0)
    mesh.N = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>>(
        raw.vn.data(), nvn, 3);
  if (raw.all_coloured && !raw.colour.empty())
    mesh.C = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>>(
        raw.colour.data(), nv, 3);

  // Groups in order of first appearance; faces outside any named group get -1.
  std::map<std::string, int> group_index;
  bool any_group = false;
  for (const auto& s : shapes) any_group |= !s.name.empty();

  size_t num_tris = 0, num_polys = 0;
  for (const auto& s : shapes) {
    num_polys += s.mesh.num_face_vertices.size();
    for (unsigned char k : s.mesh.num_face_vertices) num_tris += k >= 3 ? k - 2u : 0u;
  }
  DRAGD3D_CHECK_AS(IoError, num_polys == raw.f_lines,
                   "{}: {} face lines but {} faces read (a malformed `f` line)", path.string(),
                   raw.f_lines, num_polys);
  const int nt = static_cast<int>(num_tris);
  mesh.F.resize(nt, 3);
  Eigen::MatrixXi FUV = Eigen::MatrixXi::Constant(nt, 3, -1);
  Eigen::MatrixXi FN = Eigen::MatrixXi::Constant(nt, 3, -1);
  mesh.face_polygon.resize(nt);
  mesh.polygon_sizes.reserve(num_polys);
  Eigen::VectorXi face_material = Eigen::VectorXi::Constant(nt, -1);
  Eigen::VectorXi face_group = Eigen::VectorXi::Constant(nt, -1);
  bool any_uv = false, any_normal = false, any_material = false;

  int t = 0;
  int poly = 0;
  for (const auto& s : shapes) {
    int group = -1;
    if (!s.name.empty()) {
      auto [it, inserted] = group_index.emplace(s.name, static_cast<int>(mesh.groups.size()));
      if (inserted) mesh.groups.push_back(s.name);
      group = it->second;
    }
    size_t offset = 0;
    for (size_t f = 0; f < s.mesh.num_face_vertices.size(); ++f, ++poly) {
      const int k = s.mesh.num_face_vertices[f];
      const tinyobj::index_t* c = &s.mesh.indices[offset];
      offset += static_cast<size_t>(k);
      for (int j = 0; j < k; ++j) {
        DRAGD3D_CHECK_AS(IoError, c[j].vertex_index >= 0 && c[j].vertex_index < nv,
                         "{}: face {} refers to vertex {} (the file has {} vertices)",
                         path.string(), poly, c[j].vertex_index + 1, nv);
        DRAGD3D_CHECK_AS(IoError, c[j].texcoord_index >= -1 && c[j].texcoord_index < nvt,
                         "{}: face {} refers to texture coordinate {} (the file has {})",
                         path.string(), poly, c[j].texcoord_index + 1, nvt);
        DRAGD3D_CHECK_AS(IoError, c[j].normal_index >= -1 && c[j].normal_index < nvn,
                         "{}: face {} refers to normal {} (the file has {})", path.string(),
                         poly, c[j].normal_index + 1, nvn);
        any_uv |= c[j].texcoord_index >= 0;
        any_normal |= c[j].normal_index >= 0;
      }
      const int mat = f < s.mesh.material_ids.size() ? s.mesh.material_ids[f] : -1;
      const int m = mat >= 0 && mat < static_cast<int>(mesh.materials.size()) ? mat : -1;
      any_material |= m >= 0;
      mesh.polygon_sizes.push_back(k);
      for (int j = 1; j + 1 < k; ++j, ++t) {  // fan (0, j, j+1)
        const int corner[3] = {0, j, j + 1};
        for (int q = 0; q < 3; ++q) {
          mesh.F(t, q) = c[corner[q]].vertex_index;
          FUV(t, q) = c[corner[q]].texcoord_index;
          FN(t, q) = c[corner[q]].normal_index;
        }
        mesh.face_polygon[t] = poly;
        face_material[t] = m;
        face_group[t] = group;
      }
    }
  }
  if (any_uv) mesh.FUV = std::move(FUV);
  if (any_normal) mesh.FN = std::move(FN);
  if (!mesh.materials.empty() || any_material) mesh.face_material = std::move(face_material);
  if (any_group) mesh.face_group = std::move(face_group);
  mesh.mtllib = first_lib;
  mesh.source_path = path;
  mesh.source_format = MeshFormat::Obj;
  return mesh;
}

namespace {

/// The polygon a run of triangles [t0, t0+count) came from, when it is still the fan it was
/// read as: corners returned in the file's order. Empty when the triangulation changed.
bool fan_corners(const Mesh& mesh, int t0, int count, const Eigen::MatrixXi& A,
                 std::vector<int>& corners) {
  corners.clear();
  if (A.rows() == 0) return true;
  corners.push_back(A(t0, 0));
  corners.push_back(A(t0, 1));
  corners.push_back(A(t0, 2));
  for (int j = 1; j < count; ++j) {
    const int t = t0 + j;
    if (A(t, 0) != A(t0, 0) || A(t, 1) != A(t - 1, 2)) return false;
    corners.push_back(A(t, 2));
  }
  return true;
}

std::string corner_text(int v, int vt, int vn) {
  std::string s = std::to_string(v + 1);
  if (vt >= 0 || vn >= 0) {
    s += '/';
    if (vt >= 0) s += std::to_string(vt + 1);
    if (vn >= 0) {
      s += '/';
      s += std::to_string(vn + 1);
    }
  }
  return s;
}

std::string mtl_text(const std::vector<Material>& materials) {
  std::string s = "# written by dragd3d\n";
  auto vec = [](const Eigen::Vector3d& v) {
    return format_double(v[0]) + " " + format_double(v[1]) + " " + format_double(v[2]);
  };
  for (const Material& m : materials) {
    s += "\nnewmtl " + m.name + "\n";
    s += "Ka " + vec(m.Ka) + "\nKd " + vec(m.Kd) + "\nKs " + vec(m.Ks) + "\n";
    s += "Ns " + format_double(m.Ns) + "\n";
    if (m.d != 1.0) s += "d " + format_double(m.d) + "\n";
    if (m.illum >= 0) s += "illum " + std::to_string(m.illum) + "\n";
    for (const auto& line : m.extra_lines) s += line + "\n";
    if (!m.map_Kd.empty()) s += "map_Kd " + m.map_Kd + "\n";
  }
  return s;
}

}  // namespace

/// Copies the textures next to the output (see write_obj); returns the materials as written.
std::vector<Material> mesh_detail::place_textures(const std::vector<Material>& materials,
                                     const fs::path& out_dir) {
  std::vector<Material> out = materials;
  for (Material& m : out) {
    if (m.map_Kd.empty()) continue;
    std::error_code ec;
    const fs::path src = m.map_Kd_path;
    if (src.empty() || !fs::is_regular_file(src, ec)) {
      log::warn("texture '{}' not found; the written material keeps the reference as it was",
                m.map_Kd);
      continue;
    }
    std::string rel = m.map_Kd;
    std::replace(rel.begin(), rel.end(), '\\', '/');
    fs::path relp = fs::path(rel).lexically_normal();
    bool plain = !relp.is_absolute() && !relp.empty();
    for (const auto& part : relp) plain &= part != "..";
    if (!plain) relp = src.filename();
    const fs::path dest = out_dir / relp;
    m.map_Kd = relp.generic_string();
    m.map_Kd_path = dest;
    if (fs::exists(dest, ec) && fs::equivalent(dest, src, ec)) continue;
    fs::create_directories(dest.parent_path(), ec);
    const fs::path tmp = temporary_path_for(dest);
    fs::copy_file(src, tmp, fs::copy_options::overwrite_existing, ec);
    if (ec) {
      fs::remove(tmp, ec);
      throw IoError(fmt::format("{}: cannot copy texture from {} ({})", dest.string(),
                                src.string(), ec.message()));
    }
    commit_temporary(tmp, dest);
  }
  return out;
}

void write_obj(const Mesh& mesh, const fs::path& path) {
  check_mesh_arrays(mesh, "write_obj");
  check_not_source(mesh, path);
  const fs::path out_dir = path.parent_path().empty() ? fs::path(".") : path.parent_path();
  std::string mtl_name;
  if (!mesh.materials.empty()) {
    mtl_name = path.stem().string() + ".mtl";
    const fs::path mtl_path = out_dir / mtl_name;
    check_not_source(mesh, mtl_path);
    write_text_atomic(mtl_path, mtl_text(mesh_detail::place_textures(mesh.materials, out_dir)));
  }

  const bool uv = mesh.FUV.rows() == mesh.F.rows() && mesh.F.rows() > 0;
  const bool nrm = mesh.FN.rows() == mesh.F.rows() && mesh.F.rows() > 0;
  const int nf = mesh.num_faces();
  const bool polys = mesh.face_polygon.size() == nf && !mesh.polygon_sizes.empty();
  const bool mats = mesh.face_material.size() == nf && !mesh.materials.empty();
  const bool groups = mesh.face_group.size() == nf && !mesh.groups.empty();

  write_file_atomic(path, [&](std::ostream& out) {
    std::string s;
    s.reserve(static_cast<size_t>(mesh.V.rows()) * 40 + static_cast<size_t>(nf) * 30);
    s += "# written by dragd3d\n";
    if (!mtl_name.empty()) s += "mtllib " + mtl_name + "\n";
    const bool colours = mesh.C.rows() == mesh.V.rows() && mesh.C.cols() == 3;
    for (int i = 0; i < mesh.V.rows(); ++i) {
      s += 'v';
      mesh_detail::append_doubles(s, {mesh.V(i, 0), mesh.V(i, 1), mesh.V(i, 2)});
      if (colours) mesh_detail::append_doubles(s, {mesh.C(i, 0), mesh.C(i, 1), mesh.C(i, 2)});
      s += '\n';
    }
    for (int i = 0; i < mesh.UV.rows(); ++i) {
      s += "vt";
      mesh_detail::append_doubles(s, {mesh.UV(i, 0), mesh.UV(i, 1)});
      s += '\n';
    }
    for (int i = 0; i < mesh.N.rows(); ++i) {
      s += "vn";
      mesh_detail::append_doubles(s, {mesh.N(i, 0), mesh.N(i, 1), mesh.N(i, 2)});
      s += '\n';
    }
    out << s;
    s.clear();

    int cur_group = -2, cur_mat = -2;
    std::vector<int> cv, cuv, cn;
    int t = 0;
    while (t < nf) {
      int count = 1;
      if (polys) {
        const int p = mesh.face_polygon[t];
        const int want = p >= 0 && p < static_cast<int>(mesh.polygon_sizes.size())
                             ? mesh.polygon_sizes[static_cast<size_t>(p)] - 2
                             : 1;
        int run = 1;
        while (t + run < nf && mesh.face_polygon[t + run] == p) ++run;
        count = (run == want) ? want : 1;
        for (int j = 1; j < count; ++j) {
          if ((mats && mesh.face_material[t + j] != mesh.face_material[t]) ||
              (groups && mesh.face_group[t + j] != mesh.face_group[t]))
            count = 1;
        }
      }
      bool fan = fan_corners(mesh, t, count, mesh.F, cv) &&
                 fan_corners(mesh, t, count, uv ? mesh.FUV : Eigen::MatrixXi(), cuv) &&
                 fan_corners(mesh, t, count, nrm ? mesh.FN : Eigen::MatrixXi(), cn);
      if (!fan) {
        count = 1;
        fan_corners(mesh, t, 1, mesh.F, cv);
        fan_corners(mesh, t, 1, uv ? mesh.FUV : Eigen::MatrixXi(), cuv);
        fan_corners(mesh, t, 1, nrm ? mesh.FN : Eigen::MatrixXi(), cn);
      }
      if (groups && mesh.face_group[t] != cur_group) {
        cur_group = mesh.face_group[t];
        s += cur_group >= 0 && cur_group < static_cast<int>(mesh.groups.size())
                 ? "g " + mesh.groups[static_cast<size_t>(cur_group)] + "\n"
                 : std::string("g\n");
      }
      if (mats && mesh.face_material[t] != cur_mat) {
        cur_mat = mesh.face_material[t];
        if (cur_mat >= 0 && cur_mat < static_cast<int>(mesh.materials.size()))
          s += "usemtl " + mesh.materials[static_cast<size_t>(cur_mat)].name + "\n";
      }
      s += "f";
      for (size_t q = 0; q < cv.size(); ++q) {
        s += ' ';
        s += corner_text(cv[q], uv ? cuv[q] : -1, nrm ? cn[q] : -1);
      }
      s += '\n';
      t += count;
      if (s.size() > (1u << 20)) {
        out << s;
        s.clear();
      }
    }
    out << s;
  });
}

}  // namespace dragd3d
