#include "dragd3d/mesh/ply_io.h"

#include <algorithm>
#include <bit>
#include <cstdint>
#include <cstring>
#include <limits>
#include <optional>

#include "dragd3d/core/atomic_file.h"
#include "dragd3d/core/check.h"
#include "dragd3d/core/log.h"
#include "dragd3d/mesh/mesh_io.h"
#include "dragd3d/mesh/text_util.h"

namespace dragd3d {

namespace fs = std::filesystem;

namespace {

enum class PlyType { Int8, UInt8, Int16, UInt16, Int32, UInt32, Float32, Float64 };

std::optional<PlyType> parse_type(std::string_view s) {
  if (s == "char" || s == "int8") return PlyType::Int8;
  if (s == "uchar" || s == "uint8") return PlyType::UInt8;
  if (s == "short" || s == "int16") return PlyType::Int16;
  if (s == "ushort" || s == "uint16") return PlyType::UInt16;
  if (s == "int" || s == "int32") return PlyType::Int32;
  if (s == "uint" || s == "uint32") return PlyType::UInt32;
  if (s == "float" || s == "float32") return PlyType::Float32;
  if (s == "double" || s == "float64") return PlyType::Float64;
  return std::nullopt;
}

size_t type_size(PlyType t) {
  switch (t) {
    case PlyType::Int8:
    case PlyType::UInt8: return 1;
    case PlyType::Int16:
    case PlyType::UInt16: return 2;
    case PlyType::Int32:
    case PlyType::UInt32:
    case PlyType::Float32: return 4;
    case PlyType::Float64: return 8;
  }
  return 1;
}

bool is_integer(PlyType t) { return t != PlyType::Float32 && t != PlyType::Float64; }

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::Float32;
  bool is_list = false;
  PlyType count_type = PlyType::UInt8;
};

struct PlyElement {
  std::string name;
  uint64_t count = 0;
  std::vector<PlyProperty> props;
};

/// Reads values from the data section, binary or ASCII, with bounds checked on every read.
class PlyCursor {
 public:
  PlyCursor(const fs::path& path, std::string_view data, PlyEncoding enc)
      : path_(path), data_(data), enc_(enc) {}

  size_t remaining() const { return data_.size() - pos_; }

  double value(PlyType t, const char* what) {
    if (enc_ == PlyEncoding::Ascii) return ascii_number(what);
    const size_t n = type_size(t);
    DRAGD3D_CHECK_AS(IoError, remaining() >= n, "{}: file ends early while reading {} (truncated)",
                     path_.string(), what);
    unsigned char b[8];
    std::memcpy(b, data_.data() + pos_, n);
    pos_ += n;
    const bool swap = (enc_ == PlyEncoding::BinaryBigEndian) == (std::endian::native == std::endian::little);
    if (swap) std::reverse(b, b + n);
    switch (t) {
      case PlyType::Int8: { int8_t v; std::memcpy(&v, b, 1); return v; }
      case PlyType::UInt8: return b[0];
      case PlyType::Int16: { int16_t v; std::memcpy(&v, b, 2); return v; }
      case PlyType::UInt16: { uint16_t v; std::memcpy(&v, b, 2); return v; }
      case PlyType::Int32: { int32_t v; std::memcpy(&v, b, 4); return v; }
      case PlyType::UInt32: { uint32_t v; std::memcpy(&v, b, 4); return v; }
      case PlyType::Float32: { float v; std::memcpy(&v, b, 4); return static_cast<double>(v); }
      case PlyType::Float64: { double v; std::memcpy(&v, b, 8); return v; }
    }
    return 0.0;
  }

  /// An integer value (list counts, indices): must be integral and fit in int64.
  long long integer(PlyType t, const char* what) {
    const double v = value(t, what);
    DRAGD3D_CHECK_AS(IoError, std::isfinite(v) && v == std::floor(v) && std::fabs(v) < 9.0e15,
                     "{}: {} = {} is not an integer", path_.string(), what, mesh_detail::format_double(v));
    return static_cast<long long>(v);
  }

 private:
  double ascii_number(const char* what) {
    while (pos_ < data_.size() && std::isspace(static_cast<unsigned char>(data_[pos_]))) ++pos_;
    DRAGD3D_CHECK_AS(IoError, pos_ < data_.size(), "{}: file ends early while reading {} (truncated)",
                     path_.string(), what);
    size_t end = pos_;
    while (end < data_.size() && !std::isspace(static_cast<unsigned char>(data_[end]))) ++end;
    const std::string_view tok = data_.substr(pos_, end - pos_);
    double v = 0.0;
    DRAGD3D_CHECK_AS(IoError, mesh_detail::parse_double(tok, v), "{}: '{}' is not a number ({})",
                     path_.string(), std::string(tok.substr(0, 32)), what);
    pos_ = end;
    return v;
  }

  const fs::path& path_;
  std::string_view data_;
  PlyEncoding enc_;
  size_t pos_ = 0;
};

int find_prop(const PlyElement& e, std::initializer_list<const char*> names) {
  for (const char* n : names)
    for (size_t i = 0; i < e.props.size(); ++i)
      if (e.props[i].name == n) return static_cast<int>(i);
  return -1;
}

}  // namespace

Mesh read_ply(const fs::path& path) {
  const std::string bytes = mesh_detail::read_file_bytes(path);
  const std::string p = path.string();
  DRAGD3D_CHECK_AS(IoError, !bytes.empty(), "{}: empty file", p);
  DRAGD3D_CHECK_AS(IoError, bytes.rfind("ply", 0) == 0 && bytes.size() > 3 &&
                                (bytes[3] == '\n' || bytes[3] == '\r'),
                   "{}: not a PLY file (it must start with the line 'ply')", p);

  // Header: at most 64 KiB, lines until end_header.
  const size_t header_limit = std::min<size_t>(bytes.size(), 1u << 16);
  size_t pos = 0;
  std::optional<PlyEncoding> enc;
  std::vector<PlyElement> elements;
  bool ended = false;
  std::vector<std::string_view> tok;
  size_t line_no = 0, unknown_lines = 0;
  std::string first_unknown;
  while (pos < header_limit && !ended) {
    size_t eol = bytes.find('\n', pos);
    DRAGD3D_CHECK_AS(IoError, eol != std::string::npos && eol < header_limit,
                     "{}: PLY header has no end_header line", p);
    std::string_view line(bytes.data() + pos, eol - pos);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    pos = eol + 1;
    ++line_no;
    mesh_detail::split_ws(line, tok);
    if (tok.empty() || line_no == 1) continue;
    const std::string_view key = tok[0];
    if (key == "comment" || key == "obj_info") continue;
    if (key == "end_header") {
      ended = true;
    } else if (key == "format") {
      DRAGD3D_CHECK_AS(IoError, tok.size() == 3, "{}: header line {}: bad format line", p, line_no);
      if (tok[1] == "ascii") enc = PlyEncoding::Ascii;
      else if (tok[1] == "binary_little_endian") enc = PlyEncoding::BinaryLittleEndian;
      else if (tok[1] == "binary_big_endian") enc = PlyEncoding::BinaryBigEndian;
      else throw IoError(fmt::format("{}: unknown PLY format '{}'", p, std::string(tok[1])));
    } else if (key == "element") {
      long long n = -1;
      DRAGD3D_CHECK_AS(IoError, tok.size() == 3 && mesh_detail::parse_long(tok[2], n) && n >= 0,
                       "{}: header line {}: expected 'element NAME COUNT'", p, line_no);
      elements.push_back({std::string(tok[1]), static_cast<uint64_t>(n), {}});
    } else if (key == "property") {
      DRAGD3D_CHECK_AS(IoError, !elements.empty(), "{}: header line {}: property before any element",
                       p, line_no);
      PlyProperty prop;
      if (tok.size() == 5 && tok[1] == "list") {
        const auto ct = parse_type(tok[2]);
        const auto it = parse_type(tok[3]);
        DRAGD3D_CHECK_AS(IoError, ct && it && is_integer(*ct),
                         "{}: header line {}: bad list property types", p, line_no);
        prop = {std::string(tok[4]), *it, true, *ct};
      } else {
        const auto t = tok.size() == 3 ? parse_type(tok[1]) : std::nullopt;
        DRAGD3D_CHECK_AS(IoError, t.has_value(), "{}: header line {}: bad property line", p, line_no);
        prop = {std::string(tok[2]), *t, false, PlyType::UInt8};
      }
      elements.back().props.push_back(std::move(prop));
    } else {
      // Exporters write free text ("Created by ...") without `comment`; MeshLab and Blender read
      // such files, so it is a comment here too, with one warning once the header is whole.
      if (unknown_lines++ == 0) first_unknown = fmt::format("header line {} ('{}')", line_no, std::string(key.substr(0, 32)));
    }
  }
  DRAGD3D_CHECK_AS(IoError, ended, "{}: PLY header has no end_header line", p);
  if (unknown_lines > 0)
    log::warn("{}: {}{}; read as {}", p, first_unknown,
              unknown_lines == 1 ? std::string(" is not a PLY keyword")
                                 : fmt::format(" and {} more lines are not PLY keywords", unknown_lines - 1),
              unknown_lines == 1 ? "a comment" : "comments");
  DRAGD3D_CHECK_AS(IoError, enc.has_value(), "{}: PLY header has no format line", p);

  const std::string_view data(bytes.data() + pos, bytes.size() - pos);
  // Before any allocation: every element count must fit in the bytes that follow the header.
  {
    uint64_t need = 0;
    for (const auto& e : elements) {
      uint64_t min_bytes = 0;
      for (const auto& pr : e.props)
        min_bytes += *enc == PlyEncoding::Ascii ? 2 : type_size(pr.is_list ? pr.count_type : pr.type);
      if (min_bytes == 0) continue;
      const uint64_t avail = data.size() + 1;
      DRAGD3D_CHECK_AS(IoError, e.count <= avail / min_bytes && need + e.count * min_bytes <= avail,
                       "{}: header declares {} '{}' elements (at least {} bytes), but only {} "
                       "bytes follow the header (header and data disagree, or the file is "
                       "truncated)",
                       p, e.count, e.name, e.count * min_bytes, data.size());
      need += e.count * min_bytes;
    }
  }

  PlyCursor cur(path, data, *enc);
  Mesh mesh;
  std::vector<int> F;
  std::vector<double> corner_uv;
  bool have_vertices = false, have_corner_uv = false;
  for (const auto& e : elements) {
    if (e.name == "vertex") {
      DRAGD3D_CHECK_AS(IoError, !have_vertices, "{}: two 'vertex' elements", p);
      have_vertices = true;
      const int ix = find_prop(e, {"x"}), iy = find_prop(e, {"y"}), iz = find_prop(e, {"z"});
      DRAGD3D_CHECK_AS(IoError, ix >= 0 && iy >= 0 && iz >= 0, "{}: vertex element lacks x, y or z", p);
      DRAGD3D_CHECK_AS(IoError, e.count <= static_cast<uint64_t>(std::numeric_limits<int>::max()),
                       "{}: {} vertices is more than dragd3d supports", p, e.count);
      const int inx = find_prop(e, {"nx"}), iny = find_prop(e, {"ny"}), inz = find_prop(e, {"nz"});
      const int ir = find_prop(e, {"red", "r"}), ig = find_prop(e, {"green", "g"}),
                ib = find_prop(e, {"blue", "b"});
      const int iu = find_prop(e, {"s", "u", "texture_u", "texture_s"});
      const int iv = find_prop(e, {"t", "v", "texture_v", "texture_t"});
      const bool normals = inx >= 0 && iny >= 0 && inz >= 0;
      const bool colours = ir >= 0 && ig >= 0 && ib >= 0;
      const bool uvs = iu >= 0 && iv >= 0;
      const int n = static_cast<int>(e.count);
      mesh.V.resize(n, 3);
      if (normals) mesh.N.resize(n, 3);
      if (colours) mesh.C.resize(n, 3);
      if (uvs) mesh.UV.resize(n, 2);
      std::vector<double> vals(e.props.size());
      for (int i = 0; i < n; ++i) {
        for (size_t k = 0; k < e.props.size(); ++k) {
          const auto& pr = e.props[k];
          if (pr.is_list) {
            const long long c = cur.integer(pr.count_type, "a vertex list count");
            DRAGD3D_CHECK_AS(IoError, c >= 0 && static_cast<uint64_t>(c) <= cur.remaining(),
                             "{}: vertex {}: list length {} exceeds the file", p, i, c);
            for (long long j = 0; j < c; ++j) cur.value(pr.type, "a vertex list");
            vals[k] = 0.0;
          } else {
            vals[k] = cur.value(pr.type, "vertex data");
          }
        }
        mesh.V.row(i) << vals[ix], vals[iy], vals[iz];
        if (normals) mesh.N.row(i) << vals[inx], vals[iny], vals[inz];
        if (colours) {
          const double s = is_integer(e.props[static_cast<size_t>(ir)].type) ? 255.0 : 1.0;
          mesh.C.row(i) << vals[ir] / s, vals[ig] / s, vals[ib] / s;
        }
        if (uvs) mesh.UV.row(i) << vals[iu], vals[iv];
      }
    } else if (e.name == "face") {
      DRAGD3D_CHECK_AS(IoError, have_vertices, "{}: face element before the vertex element", p);
      DRAGD3D_CHECK_AS(IoError, e.count <= static_cast<uint64_t>(std::numeric_limits<int>::max()),
                       "{}: {} faces is more than dragd3d supports", p, e.count);
      const int ii = find_prop(e, {"vertex_indices", "vertex_index"});
      DRAGD3D_CHECK_AS(IoError, ii >= 0 && e.props[ii].is_list && is_integer(e.props[ii].type),
                       "{}: face element lacks an integer list 'vertex_indices'", p);
      const int it = find_prop(e, {"texcoord"});
      const bool tex = it >= 0 && e.props[it].is_list;
      have_corner_uv = tex;
      const long long nv = mesh.V.rows();
      std::vector<int> poly;
      std::vector<double> puv;
      for (uint64_t f = 0; f < e.count; ++f) {
        poly.clear();
        puv.clear();
        for (size_t k = 0; k < e.props.size(); ++k) {
          const auto& pr = e.props[k];
          if (!pr.is_list) {
            cur.value(pr.type, "face data");
            continue;
          }
          const long long c = cur.integer(pr.count_type, "a face's corner count");
          DRAGD3D_CHECK_AS(IoError, c >= 0 && static_cast<uint64_t>(c) <= cur.remaining(),
                           "{}: face {}: list length {} exceeds the file (truncated or corrupt)",
                           p, f, c);
          for (long long j = 0; j < c; ++j) {
            if (static_cast<int>(k) == ii) {
              const long long v = cur.integer(pr.type, "a face's vertex index");
              DRAGD3D_CHECK_AS(IoError, v >= 0 && v < nv,
                               "{}: face {} refers to vertex {} (the file has {} vertices)", p, f,
                               v, nv);
              poly.push_back(static_cast<int>(v));
            } else if (tex && static_cast<int>(k) == it) {
              puv.push_back(cur.value(pr.type, "a face's texcoord"));
            } else {
              cur.value(pr.type, "face data");
            }
          }
        }
        DRAGD3D_CHECK_AS(IoError, poly.size() >= 3, "{}: face {} has {} corners, expected at least 3",
                         p, f, poly.size());
        DRAGD3D_CHECK_AS(IoError, !tex || puv.size() == 2 * poly.size(),
                         "{}: face {}: texcoord has {} numbers, expected {}", p, f, puv.size(),
                         2 * poly.size());
        mesh.polygon_sizes.push_back(static_cast<int>(poly.size()));
        for (size_t j = 1; j + 1 < poly.size(); ++j) {
          const size_t c[3] = {0, j, j + 1};
          for (size_t q : c) {
            F.push_back(poly[q]);
            if (tex) {
              corner_uv.push_back(puv[2 * q]);
              corner_uv.push_back(puv[2 * q + 1]);
            }
          }
        }
      }
    } else if (!e.props.empty()) {  // other elements are skipped; one without properties has no data
      for (uint64_t i = 0; i < e.count; ++i)
        for (const auto& pr : e.props) {
          if (pr.is_list) {
            const long long c = cur.integer(pr.count_type, "a list count");
            DRAGD3D_CHECK_AS(IoError, c >= 0 && static_cast<uint64_t>(c) <= cur.remaining(),
                             "{}: element '{}' {}: list length {} exceeds the file", p, e.name, i, c);
            for (long long j = 0; j < c; ++j) cur.value(pr.type, "list data");
          } else {
            cur.value(pr.type, "element data");
          }
        }
    }
  }
  DRAGD3D_CHECK_AS(IoError, have_vertices, "{}: no vertex element", p);
  const int nt = static_cast<int>(F.size() / 3);
  mesh.F = Eigen::Map<const Eigen::Matrix<int, Eigen::Dynamic, 3, Eigen::RowMajor>>(F.data(), nt, 3);
  mesh.face_polygon.resize(nt);
  for (int t = 0, poly = 0; poly < static_cast<int>(mesh.polygon_sizes.size()); ++poly)
    for (int j = 0; j < mesh.polygon_sizes[static_cast<size_t>(poly)] - 2; ++j) mesh.face_polygon[t++] = poly;
  if (have_corner_uv) {
    // MeshLab's per-corner texcoords: one UV row per corner.
    mesh.UV = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor>>(
        corner_uv.data(), 3 * nt, 2);
    mesh.FUV.resize(nt, 3);
    for (int t = 0; t < nt; ++t) mesh.FUV.row(t) << 3 * t, 3 * t + 1, 3 * t + 2;
  } else if (mesh.UV.rows() > 0) {
    mesh.FUV = mesh.F;
  }
  if (mesh.N.rows() > 0) mesh.FN = mesh.F;
  mesh.source_path = path;
  mesh.source_format = MeshFormat::Ply;
  return mesh;
}

namespace {

class PlyWriter {
 public:
  explicit PlyWriter(PlyEncoding enc) : enc_(enc) {}
  template <class T>
  void put(T v) {
    if (enc_ == PlyEncoding::Ascii) {
      if constexpr (std::is_floating_point_v<T>)
        s_ += mesh_detail::format_double(static_cast<double>(v));
      else
        s_ += std::to_string(static_cast<long long>(v));
      s_ += ' ';
      return;
    }
    unsigned char b[sizeof(T)];
    std::memcpy(b, &v, sizeof(T));
    const bool swap = (enc_ == PlyEncoding::BinaryBigEndian) == (std::endian::native == std::endian::little);
    if (swap) std::reverse(b, b + sizeof(T));
    s_.append(reinterpret_cast<const char*>(b), sizeof(T));
  }
  void end_row() {
    if (enc_ == PlyEncoding::Ascii) {
      if (!s_.empty() && s_.back() == ' ') s_.back() = '\n';
    }
  }
  std::string& str() { return s_; }

 private:
  PlyEncoding enc_;
  std::string s_;
};

}  // namespace

void write_ply(const Mesh& mesh, const fs::path& path, PlyEncoding encoding) {
  check_mesh_arrays(mesh, "write_ply");
  check_not_source(mesh, path);
  const int nv = mesh.num_vertices(), nf = mesh.num_faces();
  const bool per_vertex_normals = mesh.N.rows() == nv && mesh.FN.rows() == nf && nf > 0 && mesh.FN == mesh.F;
  const bool per_vertex_uv = mesh.UV.rows() == nv && mesh.FUV.rows() == nf && nf > 0 && mesh.FUV == mesh.F;
  const bool corner_uv = !per_vertex_uv && mesh.has_uvs() && (mesh.FUV.array() >= 0).all();
  const bool colours = mesh.C.rows() == nv && nv > 0;
  if (mesh.has_normals() && !per_vertex_normals)
    log::warn("{}: per-corner normals are not written to PLY (it stores one normal per vertex)",
              path.string());

  PlyWriter w(encoding);
  std::string& s = w.str();
  s += "ply\nformat ";
  s += encoding == PlyEncoding::Ascii                ? "ascii"
       : encoding == PlyEncoding::BinaryLittleEndian ? "binary_little_endian"
                                                     : "binary_big_endian";
  s += " 1.0\ncomment written by dragd3d\n";
  s += fmt::format("element vertex {}\nproperty double x\nproperty double y\nproperty double z\n", nv);
  if (per_vertex_normals) s += "property double nx\nproperty double ny\nproperty double nz\n";
  if (colours) s += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  if (per_vertex_uv) s += "property double s\nproperty double t\n";
  s += fmt::format("element face {}\nproperty list uchar int vertex_indices\n", nf);
  if (corner_uv) s += "property list uchar double texcoord\n";
  s += "end_header\n";
  auto to_byte = [](double c) {
    return static_cast<uint8_t>(std::clamp(std::lround(std::isfinite(c) ? c * 255.0 : 0.0), 0L, 255L));
  };
  for (int i = 0; i < nv; ++i) {
    for (int k = 0; k < 3; ++k) w.put(mesh.V(i, k));
    if (per_vertex_normals)
      for (int k = 0; k < 3; ++k) w.put(mesh.N(i, k));
    if (colours)
      for (int k = 0; k < 3; ++k) w.put(to_byte(mesh.C(i, k)));
    if (per_vertex_uv)
      for (int k = 0; k < 2; ++k) w.put(mesh.UV(i, k));
    w.end_row();
  }
  for (int f = 0; f < nf; ++f) {
    w.put(static_cast<uint8_t>(3));
    for (int k = 0; k < 3; ++k) w.put(static_cast<int32_t>(mesh.F(f, k)));
    if (corner_uv) {
      w.put(static_cast<uint8_t>(6));
      for (int k = 0; k < 3; ++k)
        for (int c = 0; c < 2; ++c) w.put(mesh.UV(mesh.FUV(f, k), c));
    }
    w.end_row();
  }
  write_text_atomic(path, s);
}

}  // namespace dragd3d
