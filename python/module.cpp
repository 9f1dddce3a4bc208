// The dragd3d Python module's native half, `dragd3d._dragd3d` (docs/python.md; the public API is
// python/dragd3d/__init__.py): meshes, edits, the ARAP baseline and the metrics, each a thin
// layer over the library the CLI runs (mesh/, job/, baseline/, metrics/), so the results are the
// CLI's bit for bit. NumPy arrays in and out (V n×3 float64, F m×3 int64, copies); the edit
// specification's own JSON forms as Python dicts and lists. Long calls release the GIL and check
// for signals between iterations (Ctrl-C raises KeyboardInterrupt after the current one). Library
// errors become dragd3d.InvalidInput (a ValueError), dragd3d.IoError (an OSError), ... with the
// CLI's one-line messages. The tensors half (torch_bindings.cpp) is the one file that includes
// <torch/extension.h>.
#include <pybind11/functional.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <ATen/Parallel.h>
#include <c10/util/Exception.h>
#include <omp.h>
#include <spdlog/sinks/base_sink.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "common.h"
#include "dragd3d/core/atomic_file.h"
#include "dragd3d/core/check.h"
#include "dragd3d/core/error.h"
#include "dragd3d/core/log.h"
#include "dragd3d/core/threads.h"
#include "dragd3d/deform/edit_spec.h"
#include "dragd3d/geometry/operators.h"
#include "dragd3d/job/arap_job.h"
#include "dragd3d/job/edit_job.h"
#include "dragd3d/job/edit_outputs.h"
#include "dragd3d/mesh/mesh_io.h"
#include "dragd3d/mesh/topology.h"
#include "dragd3d/metrics/edit_metrics.h"
#include "dragd3d/render/camera.h"
#include "spec_metrics.h"

namespace dragd3d::python {

namespace fs = std::filesystem;
using nlohmann::json;

// ---- arrays -------------------------------------------------------------------------------------

namespace {

py::array as_array(py::handle obj) {
  py::object o = py::reinterpret_borrow<py::object>(obj);
  // A torch tensor: its values (a copy when it lives on another device or needs grad).
  if (py::hasattr(o, "detach") && py::hasattr(o, "numpy")) o = o.attr("detach")().attr("cpu")().attr("numpy")();
  return py::module_::import("numpy").attr("asarray")(o);
}

std::string describe(const py::array& a) {
  std::string shape = "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) shape += (i ? ", " : "") + std::to_string(a.shape(i));
  if (a.ndim() == 1) shape += ",";
  shape += ")";
  return fmt::format("{} array of shape {}", py::str(a.dtype()).cast<std::string>(), shape);
}

}  // namespace

Eigen::MatrixXd real_matrix(py::handle obj, const char* name, int cols) {
  const py::array a = as_array(obj);
  const char kind = a.dtype().kind();
  if (!(kind == 'f' || kind == 'i' || kind == 'u') || a.ndim() != 2 || a.shape(1) != cols)
    throw InvalidInput(fmt::format("{}: expected a float array of shape (n, {}), got {}", name, cols, describe(a)));
  const auto d = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(a);
  Eigen::MatrixXd M(d.shape(0), cols);
  const double* p = d.data();
  // Checked here, naming the array and the row: a NaN or an infinity inside the library shows up
  // far from its cause ("face 69 has zero area", "normalisation.scale = 0").
  for (Eigen::Index i = 0; i < M.rows(); ++i)
    for (int k = 0; k < cols; ++k) {
      const double x = p[i * cols + k];
      DRAGD3D_CHECK(std::isfinite(x), "{}[{}, {}] = {} is not finite", name, i, k, x);
      M(i, k) = x;
    }
  return M;
}

Eigen::MatrixXi index_matrix(py::handle obj, const char* name, int cols, int64_t bound, const std::string& bound_what) {
  const py::array a = as_array(obj);
  const char kind = a.dtype().kind();
  if (!(kind == 'i' || kind == 'u') || a.ndim() != 2 || a.shape(1) != cols)
    throw InvalidInput(
        fmt::format("{}: expected an integer array of shape (m, {}), got {}", name, cols, describe(a)));
  const auto d = py::array_t<int64_t, py::array::c_style | py::array::forcecast>::ensure(a);
  Eigen::MatrixXi M(d.shape(0), cols);
  const int64_t* p = d.data();
  for (Eigen::Index i = 0; i < M.rows(); ++i)
    for (int k = 0; k < cols; ++k) {
      const int64_t v = p[i * cols + k];
      DRAGD3D_CHECK(v >= std::numeric_limits<int>::min() && v <= std::numeric_limits<int>::max(),
                    "{}[{}, {}] = {} does not fit 32 bits", name, i, k, v);
      DRAGD3D_CHECK(bound < 0 || (v >= 0 && v < bound), "{}[{}, {}] = {} is out of range ({})", name, i, k, v,
                    bound_what);
      M(i, k) = static_cast<int>(v);
    }
  return M;
}

Eigen::MatrixXi face_matrix(py::handle F, Eigen::Index num_vertices, const char* positions) {
  return index_matrix(F, "F", 3, num_vertices, fmt::format("{} has {} vertices", positions, num_vertices));
}

py::array_t<double> to_numpy(const Eigen::MatrixXd& M) {
  py::array_t<double> a({static_cast<py::ssize_t>(M.rows()), static_cast<py::ssize_t>(M.cols())});
  double* p = a.mutable_data();
  for (Eigen::Index i = 0; i < M.rows(); ++i)
    for (Eigen::Index k = 0; k < M.cols(); ++k) p[i * M.cols() + k] = M(i, k);
  return a;
}

py::array_t<int64_t> to_numpy(const Eigen::MatrixXi& M) {
  py::array_t<int64_t> a({static_cast<py::ssize_t>(M.rows()), static_cast<py::ssize_t>(M.cols())});
  int64_t* p = a.mutable_data();
  for (Eigen::Index i = 0; i < M.rows(); ++i)
    for (Eigen::Index k = 0; k < M.cols(); ++k) p[i * M.cols() + k] = M(i, k);
  return a;
}

// ---- threads and messages ------------------------------------------------------------------------

namespace {

// The module's thread count: thread_count() at import, then what adaptive threads set (the CLI's
// rule, core/threads.h). It is applied only inside ThreadScope, so torch's own count, which the
// user's code and dragd3d.torch run at, stays what it was before the import.
std::atomic<int> g_threads{1};

// The library's log lines since the last delivery, from any thread (spdlog's sink mutex).
class MessageSink final : public spdlog::sinks::base_sink<std::mutex> {
 public:
  std::vector<std::pair<spdlog::level::level_enum, std::string>> take() {
    std::lock_guard lock(mutex_);
    return std::exchange(messages_, {});
  }

 protected:
  void sink_it_(const spdlog::details::log_msg& msg) override {
    messages_.emplace_back(msg.level, std::string(msg.payload.data(), msg.payload.size()));
  }
  void flush_() override {}

 private:
  std::vector<std::pair<spdlog::level::level_enum, std::string>> messages_;
};

struct Messages {
  std::shared_ptr<MessageSink> sink = std::make_shared<MessageSink>();
  py::object category;  // dragd3d.DragD3DWarning
  py::object logger;    // logging.getLogger("dragd3d")
};
Messages& messages() {
  static Messages* m = new Messages;  // never destroyed: Python owns the objects at exit
  return *m;
}

}  // namespace

ThreadScope::ThreadScope() : saved_(at::get_num_threads()) {  // also LibTorch's per-thread set-up
  // omp_set_num_threads sets the calling thread's count only (an OpenMP ICV of its own), which is
  // what at::parallel_for and CHOLMOD read; at::set_num_threads would also change torch's default
  // for new threads and rebuild its thread pool.
  const int n = g_threads.load(std::memory_order_relaxed);
  if (n != saved_) omp_set_num_threads(n);
}

ThreadScope::~ThreadScope() {
  if (omp_get_max_threads() != saved_) omp_set_num_threads(saved_);
}

void sync_log_level() {
  const int level = messages().logger.attr("getEffectiveLevel")().cast<int>();  // logging.DEBUG = 10, INFO = 20
  spdlog::set_level(level <= 10 ? spdlog::level::debug : level <= 20 ? spdlog::level::info : spdlog::level::warn);
}

void deliver_messages(bool raise) {
  Messages& m = messages();
  for (const auto& [level, text] : m.sink->take()) {
    if (level >= spdlog::level::warn) {
      if (PyErr_WarnEx(m.category.ptr(), text.c_str(), 1) < 0) {
        if (raise) throw py::error_already_set();
        PyErr_Clear();
      }
    } else {
      m.logger.attr(level <= spdlog::level::debug ? "debug" : "info")("%s", text);
    }
  }
}

namespace {

// A copy that says it is one: assigning into it raises instead of changing nothing (mesh.V[0] = x).
py::array read_only(py::array a) {
  a.attr("setflags")(py::arg("write") = false);
  return a;
}

py::array_t<int64_t> vector_to_numpy(const Eigen::VectorXi& v) {
  py::array_t<int64_t> a(static_cast<py::ssize_t>(v.size()));
  for (Eigen::Index i = 0; i < v.size(); ++i) a.mutable_data()[i] = v[i];
  return a;
}

// ---- JSON ---------------------------------------------------------------------------------------

// Non-finite floats cannot be JSON numbers; they travel as these strings until the text that the
// specification parser reads, where they become its NaN / Infinity tokens (which it reports at
// their field, as it does for a file).
constexpr const char* kNaN = "\x01NaN";
constexpr const char* kInf = "\x01Infinity";
constexpr const char* kNegInf = "\x01-Infinity";

json to_json(py::handle o, bool& non_finite, const std::string& where) {
  if (o.is_none()) return nullptr;
  if (py::isinstance<py::bool_>(o)) return o.cast<bool>();
  if (py::isinstance<py::int_>(o)) return o.cast<int64_t>();
  if (py::isinstance<py::float_>(o)) {
    const double x = o.cast<double>();
    if (std::isfinite(x)) return x;
    non_finite = true;
    return std::isnan(x) ? kNaN : x > 0 ? kInf : kNegInf;
  }
  if (py::isinstance<py::str>(o)) return o.cast<std::string>();
  if (py::isinstance<py::dict>(o)) {
    json j = json::object();
    for (auto kv : o.cast<py::dict>()) {
      if (!py::isinstance<py::str>(kv.first))
        throw InvalidInput(fmt::format("{}: keys must be strings, got {}", where.empty() ? "spec" : where,
                                       py::repr(kv.first).cast<std::string>()));
      const std::string k = kv.first.cast<std::string>();
      j[k] = to_json(kv.second, non_finite, where.empty() ? k : where + "." + k);
    }
    return j;
  }
  if (py::isinstance<py::list>(o) || py::isinstance<py::tuple>(o)) {
    json j = json::array();
    size_t i = 0;
    for (auto item : o) j.push_back(to_json(item, non_finite, fmt::format("{}[{}]", where, i++)));
    return j;
  }
  if (py::hasattr(o, "__fspath__")) return py::module_::import("os").attr("fspath")(o).cast<std::string>();
  if (py::hasattr(o, "tolist")) return to_json(o.attr("tolist")(), non_finite, where);  // NumPy arrays and scalars
  throw InvalidInput(fmt::format("{}: {} is not a JSON value", where.empty() ? "spec" : where,
                                 py::str(py::type::of(o).attr("__name__")).cast<std::string>()));
}

py::object to_python(const json& j) {
  switch (j.type()) {
    case json::value_t::null: return py::none();
    case json::value_t::boolean: return py::bool_(j.get<bool>());
    case json::value_t::number_integer: return py::int_(j.get<int64_t>());
    case json::value_t::number_unsigned: return py::int_(j.get<uint64_t>());
    case json::value_t::number_float: return py::float_(j.get<double>());
    case json::value_t::string: return py::str(j.get<std::string>());
    case json::value_t::array: {
      py::list l;
      for (const json& x : j) l.append(to_python(x));
      return l;
    }
    case json::value_t::object: {
      py::dict d;
      for (auto it = j.begin(); it != j.end(); ++it) d[py::str(it.key())] = to_python(it.value());
      return d;
    }
    default: return py::none();
  }
}

// `j` as text with the marked non-finite numbers as bare tokens.
std::string dump_with_tokens(const json& j) {
  std::string s = j.dump();
  for (const auto& [mark, token] : {std::pair{"\"\\u0001NaN\"", "NaN"}, std::pair{"\"\\u0001Infinity\"", "Infinity"},
                                    std::pair{"\"\\u0001-Infinity\"", "-Infinity"}}) {
    const std::string m = mark;
    for (size_t p = s.find(m); p != std::string::npos; p = s.find(m, p)) s.replace(p, m.size(), token);
  }
  return s;
}

std::string read_text(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// The specification `source` (a path or a dict) with `overrides` merged in, as `dragd3d edit`
// loads it (job/edit_job.h). A dict's relative paths, and a relative "output" among the overrides,
// are relative to the current folder. A non-finite number goes to the parser as its NaN token, so
// the message is the one a file with that number gets.
EditSpec load_spec(py::handle source, const py::dict& overrides) {
  bool non_finite = false;
  const json o = to_json(overrides, non_finite, "");
  const fs::path cwd = fs::current_path();
  if (py::isinstance<py::dict>(source)) {
    const json j = to_json(source, non_finite, "");
    if (non_finite) {
      parse_edit_spec_text(dump_with_tokens(merge_overrides(j, o)), cwd, "spec");
      throw InvalidInput("spec: a number is not finite");  // not reached: the parser names it
    }
    return load_edit_spec_json(j, cwd, "spec", o, cwd);
  }
  if (!py::isinstance<py::str>(source) && !py::hasattr(source, "__fspath__"))
    throw InvalidInput(fmt::format("spec: expected a path or a dict, got {}",
                                   py::str(py::type::of(source).attr("__name__")).cast<std::string>()));
  const fs::path path = py::module_::import("os").attr("fspath")(source).cast<std::string>();
  if (non_finite) {
    parse_edit_spec(path);  // the file's own errors first, as load_edit_spec reports them
    const fs::path base = path.parent_path().empty() ? fs::path(".") : path.parent_path();
    parse_edit_spec_text(dump_with_tokens(merge_overrides(json::parse(read_text(path)), o)), fs::absolute(base),
                         path.filename().string());
    throw InvalidInput(fmt::format("{}: a number is not finite", path.filename().string()));
  }
  return load_edit_spec(path, o, cwd);
}

py::dict terms_dict(const json& line) { return to_python(line).cast<py::dict>(); }

std::vector<Eigen::Vector3d> target_rows(py::handle T, const char* name) {
  const Eigen::MatrixXd M = real_matrix(T, name, 3);
  std::vector<Eigen::Vector3d> out;
  for (Eigen::Index i = 0; i < M.rows(); ++i) out.emplace_back(M.row(i).transpose());
  return out;
}

// A folder that removes itself (an array-built edit's copy of its mesh).
struct TempDir {
  fs::path path;
  TempDir() {
    std::random_device rd;
    for (int attempt = 0; attempt < 100; ++attempt) {
      const fs::path p = fs::temp_directory_path() / fmt::format("dragd3d-py-{:016x}", (uint64_t(rd()) << 32) | rd());
      std::error_code ec;
      if (fs::create_directory(p, ec)) {
        path = p;
        return;
      }
    }
    throw IoError(fmt::format("{}: cannot create a temporary folder", fs::temp_directory_path().string()));
  }
  ~TempDir() {
    std::error_code ec;
    if (!path.empty()) fs::remove_all(path, ec);
  }
};

// `spec` (a dict) naming, with V and F given, a temporary OFF file of them (shortest round-trip
// numbers: the same doubles) that lives as long as `temp`; else `spec` as it is.
py::object with_arrays(py::handle spec, py::handle V, py::handle F, std::unique_ptr<TempDir>& temp) {
  if (V.is_none() && F.is_none()) return py::reinterpret_borrow<py::object>(spec);
  Mesh m;
  m.V = real_matrix(V, "V", 3);
  m.F = face_matrix(F, m.V.rows());
  temp = std::make_unique<TempDir>();
  const fs::path mesh_path = temp->path / "mesh.off";
  write_mesh(m, mesh_path);
  py::object spec_obj = spec.attr("copy")();
  spec_obj["mesh"] = mesh_path.string();
  return spec_obj;
}

// ---- Edit ---------------------------------------------------------------------------------------

class PyEdit {
 public:
  // From a specification (path or dict) with overrides; or, with V and F, from arrays (a
  // temporary mesh file that lives as long as the edit).
  PyEdit(py::handle spec, const py::dict& overrides, py::handle V, py::handle F) {
    module_call([&] {
      EditSpec es = load_spec(with_arrays(spec, V, F, temp_), overrides);
      EditJobOptions options;
      options.write_outputs = false;
      options.quiet = true;
      options.info = [](const std::string& line) { log::info("{}", line); };  // to `logging` (model loading)
      py::gil_scoped_release release;
      job_ = std::make_unique<EditJob>(std::move(es), options);  // logs its warnings (job/edit_warnings.h)
    });
  }

  // n iterations (fewer when the spec's `iterations` are reached first); the callback, when
  // given, gets each log line and stops the loop by returning False. Returns the last line.
  // The callback runs at the user's thread count, outside the module's calls.
  py::object iterate(int64_t n, const py::object& callback) {
    py::object last = py::none();
    for (int64_t i = 0; i < n; ++i) {
      const json line = locked([&] {
        json l;
        if (job_->edit().iteration() < job_->spec().iterations) {
          job_->step({}, l);
          lines_.push_back(l);
        }
        return l;
      });
      if (line.is_null()) break;  // all iterations done
      last = terms_dict(line);
      if (!callback.is_none()) {
        const py::object r = callback(last);
        if (!r.is_none() && !r.cast<bool>()) break;
      }
      if (PyErr_CheckSignals() != 0) throw py::error_already_set();
    }
    return last;
  }

  py::object step(int64_t n) {
    DRAGD3D_CHECK(n >= 1, "step: n = {} must be >= 1", n);
    const int64_t left = job_->spec().iterations - iteration();
    DRAGD3D_CHECK(left > 0, "step: the edit has done all its {} iterations (raise `iterations`)", job_->spec().iterations);
    return iterate(n, py::none());
  }

  py::object run(const std::optional<int64_t>& iterations, const py::object& callback) {
    const int64_t left = job_->spec().iterations - iteration();
    if (iterations) DRAGD3D_CHECK(*iterations >= 0, "run: iterations = {} must be >= 0", *iterations);
    return iterate(iterations ? std::min(*iterations, left) : left, callback);
  }

  // The change is recorded as the job's target_schedule records a server job's (applied before
  // the next iteration), so the saved specification replays it.
  void set_targets(py::handle T) {
    const std::vector<Eigen::Vector3d> t = target_rows(T, "T");
    locked([&] {
      job_->edit().set_targets(t);
      const int64_t it = job_->edit().iteration();
      if (!changes_.empty() && changes_.back().iteration == it) changes_.pop_back();
      changes_.push_back({it, t});
    });
  }

  py::array_t<double> vertices() {
    return to_numpy(locked([&] { return job_->output_vertices(job_->edit().vertices()); }));
  }
  py::array_t<double> handle_positions() { return to_numpy(locked([&] { return job_->edit().handle_positions(); })); }
  py::dict evaluate() { return terms_dict(locked([&] { return edit_log_line(job_->edit().evaluate()); })); }
  py::dict summary() {
    return terms_dict(locked([&] { return job_->summary(job_->edit().iteration() < job_->spec().iterations); }));
  }

  // Per face of the whole mesh (m, 3, 3), in the input's face order: the rotations R_f or the
  // stretches S_f at the current parameters (the identity outside the region), or the face
  // Jacobians J_f = Vᵀ∇_fᵀ of the current vertices, ∇ of the rest mesh (input frame).
  py::array_t<double> face_matrices(const std::string& which) {
    std::vector<double> out;
    const int64_t m = job_->mesh().num_faces();
    locked([&] {
      Edit& edit = job_->edit();
      out.assign(static_cast<size_t>(m) * 9, 0.0);
      if (which == "jacobians") {
        const Mesh& mesh = job_->mesh();
        const Eigen::MatrixXd GV = gradient_operator(mesh.V, mesh.F) * edit.vertices();  // row 3f + c, column r
        for (int64_t f = 0; f < m; ++f)
          for (int r = 0; r < 3; ++r)
            for (int c = 0; c < 3; ++c) out[static_cast<size_t>(9 * f + 3 * r + c)] = GV(3 * f + c, r);
        return;
      }
      const at::Tensor roi = (which == "rotations" ? edit.face_rotations() : edit.face_stretches())
                                 .detach().cpu().to(at::kDouble).contiguous();  // [m_roi, 3, 3]
      for (int64_t f = 0; f < m; ++f)
        for (int k = 0; k < 3; ++k) out[static_cast<size_t>(9 * f + 4 * k)] = 1.0;
      const Eigen::VectorXi& to_full = edit.roi().face_to_full;
      const double* p = roi.data_ptr<double>();
      for (Eigen::Index i = 0; i < to_full.size(); ++i)
        std::copy(p + 9 * i, p + 9 * i + 9, out.begin() + 9 * static_cast<ptrdiff_t>(to_full[i]));
    });
    py::array_t<double> a({static_cast<py::ssize_t>(m), py::ssize_t{3}, py::ssize_t{3}});
    std::copy(out.begin(), out.end(), a.mutable_data());
    return a;
  }

  // What `dragd3d edit` writes (job/edit_job.h, edit_outputs.h) for the state reached: the mesh
  // (the input's format and name), log.jsonl (the lines so far and the final one), the
  // pictures and report.html, and a spec.resolved.json that reproduces the saved mesh bit for
  // bit at the same thread count: it names a copy of the input mesh in input/ (an array-built
  // edit's temporary file goes with the object), its iterations are those done and its
  // target_schedule has the targets set since (as a server job's saved spec, docs/serve.md).
  // Previews and frames are made while the CLI's loop runs, so there are none.
  void save(const fs::path& folder, bool renders, bool report) {
    locked([&] {
      const fs::path& out = folder;
      check_output_folder(out);
      std::error_code ec;
      fs::create_directories(out / "input", ec);
      DRAGD3D_CHECK_AS(IoError, !ec, "output = {}: cannot create the folder ({})", out.string(), ec.message());
      Edit& edit = job_->edit();
      const bool partial = edit.iteration() < job_->spec().iterations;
      EditOutputOptions oo;
      oo.preview_every = 0;
      oo.frame_every = 0;
      oo.renders = renders;
      oo.report = report;
      oo.quiet = true;
      const json spec = replay_spec();
      EditOutputs outputs(out, job_->mesh(), job_->spec(), job_->resolved(), edit, oo);
      for (const json& line : lines_) outputs.on_iteration(edit, line);
      const json summary = job_->summary(partial);
      std::string log;
      for (const json& line : lines_) log += line.dump() + "\n";
      log += summary.dump() + "\n";
      const fs::path name = job_->mesh().source_path.filename();
      write_mesh(job_->input_mesh(), out / "input" / name);
      const Mesh result = job_->output_mesh(edit.vertices());  // the file's mesh, normals recomputed
      write_mesh(result, out / name);
      write_text_atomic(out / "spec.resolved.json", spec.dump(1) + "\n");
      outputs.finish(edit, result, summary, spec, partial);
      write_text_atomic(out / "log.jsonl", log);
    });
  }

  int64_t iteration() {
    return locked([&] { return job_->edit().iteration(); });
  }
  int64_t iterations() const { return job_->spec().iterations; }
  py::object resolved_spec() { return to_python(locked([&] { return replay_spec(false); })); }
  py::list log() {
    const std::vector<json> lines = locked([&] { return lines_; });
    py::list l;
    for (const json& line : lines) l.append(to_python(line));
    return l;
  }
  py::array_t<int64_t> roi_faces() const {
    const std::vector<int>& f = job_->resolved().settings.region_faces;
    Eigen::VectorXi v(static_cast<Eigen::Index>(f.size()));
    for (size_t i = 0; i < f.size(); ++i) v[static_cast<Eigen::Index>(i)] = f[i];
    return vector_to_numpy(v);
  }
  const Mesh& mesh() const { return job_->mesh(); }
  int flipped_faces() {
    return locked([&] { return job_->edit().flipped_faces(); });
  }

 private:
  // `fn` as a call of the module (its threads, its messages) without the GIL, holding the lock.
  template <class Fn>
  auto locked(Fn&& fn) -> decltype(fn()) {
    return module_call([&]() -> decltype(fn()) {
      py::gil_scoped_release release;
      std::lock_guard lock(mutex_);
      return fn();
    });
  }

  // The resolved specification of the state reached (`for_save`: the mesh as input/NAME and no
  // output folder, see save): its iterations are those done (the spec's own while none are), its
  // target_schedule the spec's merged with the targets set from Python (where both change them
  // at one iteration, the spec's win, as step() applies them after set_targets). An entry at the
  // iterations done is never applied: it carries the current targets for a run that goes on.
  json replay_spec(bool for_save = true) const {
    EditSpec spec = job_->spec();
    for (const TargetChange& c : changes_)
      if (std::none_of(spec.target_schedule.begin(), spec.target_schedule.end(),
                       [&](const TargetChange& s) { return s.iteration == c.iteration; }))
        spec.target_schedule.push_back(c);
    std::sort(spec.target_schedule.begin(), spec.target_schedule.end(),
              [](const TargetChange& a, const TargetChange& b) { return a.iteration < b.iteration; });
    if (const int64_t done = job_->edit().iteration(); done > 0) spec.iterations = static_cast<int>(done);
    json j = resolved_spec_json(spec, job_->resolved());
    if (for_save) {
      j["mesh"] = (fs::path("input") / job_->mesh().source_path.filename()).string();
      j.erase("output");
    }
    return j;
  }

  std::unique_ptr<TempDir> temp_;  // destroyed after job_ (declared first)
  std::unique_ptr<EditJob> job_;
  std::vector<json> lines_;
  std::vector<TargetChange> changes_;  // set_targets: before which iteration, the targets
  std::mutex mutex_;  // a step (without the GIL) against another thread's calls
};

// ---- ARAP and metrics ----------------------------------------------------------------------------

py::array_t<double> arap(py::handle spec, const py::dict& overrides, py::handle V, py::handle F,
                         const std::string& method, int iterations, double tolerance) {
  return module_call([&] {
  std::unique_ptr<TempDir> temp;
  const EditSpec es = load_spec(with_arrays(spec, V, F, temp), overrides);
  DRAGD3D_CHECK(method == "sre_arap" || method == "arap", "method = \"{}\": expected sre_arap or arap", method);
  DRAGD3D_CHECK(iterations > 0, "iterations = {} must be > 0", iterations);
  DRAGD3D_CHECK(std::isfinite(tolerance) && tolerance >= 0, "tolerance must be finite and >= 0");
  ArapJobOptions opt;
  opt.method = method;
  opt.iterations = iterations;
  opt.tolerance = tolerance;
  Eigen::MatrixXd out;
  {
    py::gil_scoped_release release;
    const Mesh mesh = read_mesh(es.mesh);
    const ResolvedEdit resolved = resolve_edit_spec(es, mesh);
    out = run_arap_job(mesh, resolved, es.name, opt).vertices;
  }
  return to_numpy(out);
  });
}

py::object metrics(py::handle rest, py::handle result, py::handle F, py::handle spec, bool self_intersections) {
  return module_call([&] {
  Mesh input;
  input.V = real_matrix(rest, "rest", 3);
  input.F = face_matrix(F, input.V.rows(), "rest");
  const Eigen::MatrixXd V1 = real_matrix(result, "result", 3);
  DRAGD3D_CHECK(V1.rows() == input.V.rows(), "result: {} vertices, but rest has {}: a result must keep its input's vertices",
                V1.rows(), input.V.rows());
  MetricsOptions opt;
  std::string spec_name;
  if (!spec.is_none()) {
    const EditSpec es = load_spec(spec, py::dict());
    spec_name = es.spec_path.empty() ? es.name : es.spec_path.string();
    opt = app::metrics_options(resolve_edit_spec(es, input), input);
  }
  opt.self_intersections = self_intersections;
  json j;
  {
    py::gil_scoped_release release;
    j = compute_edit_metrics(input.V, input.F, V1, input.F, opt).to_json();
  }
  j["spec"] = spec_name.empty() ? json(nullptr) : json(spec_name);
  return to_python(j);
  });
}

// ---- operators ----------------------------------------------------------------------------------

// A sparse matrix as the (data, indices, indptr, shape) of scipy.sparse.csr_matrix.
py::tuple csr_parts(const SparseMatrixd& M) {
  Eigen::SparseMatrix<double, Eigen::RowMajor> R = M;
  R.makeCompressed();
  py::array_t<double> data(R.nonZeros());
  py::array_t<int64_t> indices(R.nonZeros()), indptr(R.rows() + 1);
  std::copy(R.valuePtr(), R.valuePtr() + R.nonZeros(), data.mutable_data());
  std::copy(R.innerIndexPtr(), R.innerIndexPtr() + R.nonZeros(), indices.mutable_data());
  std::copy(R.outerIndexPtr(), R.outerIndexPtr() + R.rows() + 1, indptr.mutable_data());
  return py::make_tuple(data, indices, indptr, py::make_tuple(R.rows(), R.cols()));
}

// ∇ (3m×n), A (3m×3m diagonal) and L = ∇ᵀA∇ (n×n) of geometry/operators.h, as CSR parts.
py::tuple operators(py::handle V, py::handle F) {
  return module_call([&] {
    const Eigen::MatrixXd Vm = real_matrix(V, "V", 3);
    const Eigen::MatrixXi Fm = face_matrix(F, Vm.rows());
    SparseMatrixd G, A, L;
    {
      py::gil_scoped_release release;
      G = gradient_operator(Vm, Fm);
      const Eigen::VectorXd a = mass_matrix_diagonal(Vm, Fm);
      A.resize(a.size(), a.size());
      std::vector<Eigen::Triplet<double>> t;
      for (Eigen::Index i = 0; i < a.size(); ++i) t.emplace_back(i, i, a[i]);
      A.setFromTriplets(t.begin(), t.end());
      L = cotangent_laplacian(Vm, Fm);
    }
    return py::make_tuple(csr_parts(G), csr_parts(A), csr_parts(L));
  });
}

// ---- meshes -------------------------------------------------------------------------------------

py::dict material_dict(const Material& m) {
  py::dict d;
  d["name"] = m.name;
  d["Ka"] = std::vector<double>{m.Ka[0], m.Ka[1], m.Ka[2]};
  d["Kd"] = std::vector<double>{m.Kd[0], m.Kd[1], m.Kd[2]};
  d["Ks"] = std::vector<double>{m.Ks[0], m.Ks[1], m.Ks[2]};
  d["Ns"] = m.Ns;
  d["d"] = m.d;
  d["map_Kd"] = m.map_Kd;
  d["map_Kd_path"] = m.map_Kd_path.string();
  return d;
}

// Translates the library's errors to the module's exception classes (created in init below).
struct Exceptions {
  py::object error, invalid_input, io_error, topology_error, solver_error, model_load_error;
};
Exceptions& exceptions() {
  static Exceptions* e = new Exceptions;  // never destroyed: Python owns the objects at exit
  return *e;
}

py::object make_exception(py::module_& m, const char* name, py::object bases, const char* doc) {
  PyObject* type = PyErr_NewExceptionWithDoc((std::string("dragd3d.") + name).c_str(), doc, bases.ptr(), nullptr);
  if (!type) throw py::error_already_set();
  py::object t = py::reinterpret_steal<py::object>(type);
  m.attr(name) = t;
  return t;
}

}  // namespace

}  // namespace dragd3d::python

PYBIND11_MODULE(_dragd3d, m) {
  namespace py = pybind11;
  using namespace dragd3d;
  using namespace dragd3d::python;
  m.doc() = "dragd3d's native half; use the `dragd3d` package (docs/python.md).";

  py::module_ builtins = py::module_::import("builtins");
  Exceptions& ex = exceptions();
  ex.error = make_exception(m, "Error", builtins.attr("Exception"), "Base of every dragd3d error (one-line message).");
  ex.invalid_input = make_exception(m, "InvalidInput", py::make_tuple(ex.error, builtins.attr("ValueError")),
                                    "A bad argument, specification field or index (a ValueError).");
  ex.io_error = make_exception(m, "IoError", py::make_tuple(ex.error, builtins.attr("OSError")),
                               "A file that cannot be read, parsed or written (an OSError).");
  ex.topology_error = make_exception(m, "TopologyError", py::make_tuple(ex.error, builtins.attr("ValueError")),
                                     "A mesh whose connectivity does not allow the operation (a ValueError).");
  ex.solver_error = make_exception(m, "SolverError", py::make_tuple(ex.error, builtins.attr("RuntimeError")),
                                   "A numerical failure: a factorisation, a non-finite loss (a RuntimeError).");
  ex.model_load_error = make_exception(m, "ModelLoadError", py::make_tuple(ex.error, builtins.attr("OSError")),
                                       "A model folder or checkpoint that cannot be loaded (an OSError).");
  py::register_exception_translator([](std::exception_ptr p) {
    Exceptions& e = exceptions();
    try {
      if (p) std::rethrow_exception(p);
    } catch (const InvalidInput& x) {
      PyErr_SetString(e.invalid_input.ptr(), x.what());
    } catch (const IoError& x) {
      PyErr_SetString(e.io_error.ptr(), x.what());
    } catch (const TopologyError& x) {
      PyErr_SetString(e.topology_error.ptr(), x.what());
    } catch (const SolverError& x) {
      PyErr_SetString(e.solver_error.ptr(), x.what());
    } catch (const ModelLoadError& x) {
      PyErr_SetString(e.model_load_error.ptr(), x.what());
    } catch (const Error& x) {
      PyErr_SetString(e.error.ptr(), x.what());
    } catch (const c10::Error& x) {
      const std::string w = x.what_without_backtrace();
      PyErr_SetString(PyExc_RuntimeError, w.substr(0, w.find('\n')).c_str());
    } catch (const nlohmann::json::exception& x) {
      PyErr_SetString(e.invalid_input.ptr(), x.what());
    }
  });

  // The library's log lines go to Python: warnings to `warnings` (filterable, -W error), the rest
  // to `logging` (deliver_messages, after each call), not to the process's stdout.
  Messages& msg = messages();
  msg.category = make_exception(m, "DragD3DWarning", builtins.attr("UserWarning"),
                                "What dragd3d warns about (docs/python.md \"Warnings\"); filter it with the warnings module.");
  msg.logger = py::module_::import("logging").attr("getLogger")("dragd3d");
  spdlog::set_default_logger(std::make_shared<spdlog::logger>("dragd3d", msg.sink));
  spdlog::set_level(spdlog::level::warn);

  // The CLI's thread count (DRAGD3D_THREADS or the machine's cores; adaptive unless fixed), for
  // the module's own calls only (ThreadScope): torch's count stays as the user has it.
  g_threads = thread_count();
  enable_adaptive_threads([] { return g_threads.load(); }, [](int n) {
    g_threads = n;
    omp_set_num_threads(n);  // the thread in adapt_threads() is inside a ThreadScope
  });

  m.def("_threads", [] { return g_threads.load(); }, "The thread count of the module's own calls (Edit, arap, metrics).");
  m.attr("_openmp_spin_count") = detail::kOpenmpSpinCount;

  py::class_<Mesh>(m, "Mesh", R"doc(A triangle mesh with what its file carries, in the file's vertex order.

Attributes are read-only NumPy copies (assign a whole new array to change V or F): V (n, 3) float64 positions, F (m, 3) int64 triangles (0-based,
counter-clockwise = outward), UV (t, 2) float64 texture coordinates with FUV (m, 3) int64 corner
indices, N (k, 3) float64 normals with FN (m, 3), C (n, 3) vertex colours in [0, 1],
face_material / face_group (m,) int64 (-1 = none) into materials (list of dicts) / groups
(list of str), source_path and format. Empty arrays where the file has none. Assigning V or F
replaces them; write_mesh writes everything back. `V, F = mesh` unpacks the two arrays.)doc")
      .def(py::init([](py::handle V, py::handle F) {
             Mesh mesh;
             mesh.V = real_matrix(V, "V", 3);
             mesh.F = face_matrix(F, mesh.V.rows());
             return mesh;
           }),
           py::arg("V"), py::arg("F"), "A mesh of positions V (n, 3) and triangles F (m, 3) only.")
      .def("__iter__", [](const Mesh& s) { return py::iter(py::make_tuple(read_only(to_numpy(s.V)), read_only(to_numpy(s.F)))); },
           "V, F = mesh: the positions and the triangles")
      .def_property("V", [](const Mesh& s) { return read_only(to_numpy(s.V)); },
                    [](Mesh& s, py::handle V) { s.V = real_matrix(V, "V", 3); }, "(n, 3) float64 positions")
      .def_property("F", [](const Mesh& s) { return read_only(to_numpy(s.F)); },
                    [](Mesh& s, py::handle F) { s.F = face_matrix(F, s.V.rows()); }, "(m, 3) int64 triangles")
      .def_property_readonly("UV", [](const Mesh& s) { return read_only(to_numpy(s.UV)); }, "(t, 2) float64 texture coordinates")
      .def_property_readonly("FUV", [](const Mesh& s) { return read_only(to_numpy(s.FUV)); }, "(m, 3) int64 indices into UV")
      .def_property_readonly("N", [](const Mesh& s) { return read_only(to_numpy(s.N)); }, "(k, 3) float64 normals")
      .def_property_readonly("FN", [](const Mesh& s) { return read_only(to_numpy(s.FN)); }, "(m, 3) int64 indices into N")
      .def_property_readonly("C", [](const Mesh& s) { return read_only(to_numpy(s.C)); }, "(n, 3) float64 vertex colours")
      .def_property_readonly("face_material", [](const Mesh& s) { return vector_to_numpy(s.face_material); },
                             "(m,) int64 index into materials, -1 = none (empty: no materials)")
      .def_property_readonly("face_group", [](const Mesh& s) { return vector_to_numpy(s.face_group); },
                             "(m,) int64 index into groups, -1 = none (empty: no groups)")
      .def_property_readonly("materials", [](const Mesh& s) {
             py::list l;
             for (const Material& mat : s.materials) l.append(material_dict(mat));
             return l;
           }, "The materials as dicts (name, Ka, Kd, Ks, Ns, d, map_Kd, map_Kd_path)")
      .def_property_readonly("groups", [](const Mesh& s) { return s.groups; }, "Group names")
      .def_property_readonly("source_path", [](const Mesh& s) { return s.source_path.string(); },
                             "The file it was read from ('' if built in memory)")
      .def_property_readonly("format", [](const Mesh& s) { return std::string(mesh_format_name(s.source_format)); },
                             "The file's format: obj, ply, off, gltf, glb")
      .def_property_readonly("num_vertices", &Mesh::num_vertices, "n")
      .def_property_readonly("num_faces", &Mesh::num_faces, "m")
      .def("__repr__", [](const Mesh& s) {
        return fmt::format("<dragd3d.Mesh {} vertices, {} faces{}{}>", s.num_vertices(), s.num_faces(),
                           s.has_uvs() ? ", UVs" : "", s.materials.empty() ? "" : fmt::format(", {} materials", s.materials.size()));
      });

  m.def("_read_mesh", [](const fs::path& path) {
        return module_call([&] {
          py::gil_scoped_release release;
          return read_mesh(path);
        });
      }, py::arg("path"), "The native read_mesh (use dragd3d.read_mesh).");
  m.def("_write_mesh", [](const fs::path& path, const Mesh& mesh, py::handle V) {
        module_call([&] {
          Mesh out = mesh;
          if (!V.is_none()) {
            out.V = real_matrix(V, "V", 3);
            DRAGD3D_CHECK(out.V.rows() == mesh.V.rows(), "V: {} rows, but the mesh has {} vertices", out.V.rows(),
                          mesh.V.rows());
          }
          py::gil_scoped_release release;
          write_mesh(out, path);
        });
      }, py::arg("path"), py::arg("mesh"), py::arg("V") = py::none(), "The native write_mesh (use dragd3d.write_mesh).");

  py::class_<Camera>(m, "Camera", R"doc(A perspective camera looking at the origin (DESIGN §1.6): eye =
distance·(cos e·sin a, sin e, cos e·cos a), angles in degrees, the vertical field of view fov_deg,
distances in the normalised frame, up (0, -1, 0), image row 0 at the top.)doc")
      .def(py::init([](double elevation_deg, double azimuth_deg, double distance, double fov_deg, int resolution,
                       std::optional<int> width, std::optional<int> height) {
             Camera c;
             c.elevation_deg = elevation_deg;
             c.azimuth_deg = azimuth_deg;
             c.distance = distance;
             c.fov_deg = fov_deg;
             c.width = width.value_or(resolution);
             c.height = height.value_or(resolution);
             DRAGD3D_CHECK(c.width > 0 && c.height > 0, "Camera: width and height must be > 0, got {}×{}", c.width, c.height);
             return c;
           }),
           py::arg("elevation_deg") = 15.0, py::arg("azimuth_deg") = 0.0, py::arg("distance") = 3.0,
           py::arg("fov_deg") = 60.0, py::arg("resolution") = 512, py::arg("width") = py::none(),
           py::arg("height") = py::none())
      .def_readwrite("elevation_deg", &Camera::elevation_deg, "degrees above the equator")
      .def_readwrite("azimuth_deg", &Camera::azimuth_deg, "degrees about the up axis, 0 = the +z side")
      .def_readwrite("distance", &Camera::distance, "eye distance from the origin, normalised frame")
      .def_readwrite("fov_deg", &Camera::fov_deg, "vertical field of view, degrees")
      .def_readwrite("width", &Camera::width, "image width, pixels")
      .def_readwrite("height", &Camera::height, "image height, pixels")
      .def("view_projection", [](const Camera& c) {
        const Eigen::Matrix4d M = c.view_projection();
        return to_numpy(Eigen::MatrixXd(M));
      }, "(4, 4) float64 view-projection matrix (OpenGL conventions)")
      .def("__repr__", [](const Camera& c) {
        return fmt::format("Camera(elevation_deg={}, azimuth_deg={}, distance={}, fov_deg={}, width={}, height={})",
                           c.elevation_deg, c.azimuth_deg, c.distance, c.fov_deg, c.width, c.height);
      });
  m.def("canonical_view", &canonical_view, py::arg("name"), py::arg("resolution") = 512,
        "canonical_view(name, resolution=512) -> Camera: 'front', 'side', 'back' or 'top' (the previews' views).");

  py::class_<PyEdit>(m, "_Edit", "The native edit (use dragd3d.Edit).")
      .def(py::init<py::handle, const py::dict&, py::handle, py::handle>(), py::arg("spec"), py::arg("overrides"),
           py::arg("V") = py::none(), py::arg("F") = py::none())
      .def("_constructed", [](py::handle self) {
        // False for an object whose __init__ raised (its methods must not be called).
        auto* inst = reinterpret_cast<py::detail::instance*>(self.ptr());
        return inst->get_value_and_holder().holder_constructed();
      })
      .def("step", &PyEdit::step, py::arg("n") = 1)
      .def("run", &PyEdit::run, py::arg("iterations") = py::none(), py::arg("callback") = py::none())
      .def("set_targets", &PyEdit::set_targets, py::arg("T"))
      .def_property_readonly("vertices", &PyEdit::vertices,
                             "(n, 3) float64: the whole mesh at the current parameters, the input's frame and units "
                             "(vertices outside the region are the input's, bit for bit)")
      .def_property_readonly("handle_positions", &PyEdit::handle_positions,
                             "(k, 3) float64: the tracked handle points now, the input's frame")
      .def_property_readonly("iteration", &PyEdit::iteration, "Iterations done")
      .def_property_readonly("iterations", &PyEdit::iterations, "The spec's iteration count (where run() stops)")
      .def_property_readonly("resolved_spec", &PyEdit::resolved_spec,
                             "spec.resolved.json's content as a dict: every default filled in, handles as face + "
                             "barycentric + target; Edit.from_spec of it repeats the run")
      .def_property_readonly("log", &PyEdit::log, "The log.jsonl lines of the iterations done (list of dicts)")
      .def_property_readonly("region_faces", &PyEdit::roi_faces,
                             "(r,) int64: the region's face indices (empty: the whole mesh)")
      .def_property_readonly("mesh", &PyEdit::mesh, "The input Mesh (what the spec's mesh file holds)")
      .def("flipped_faces", &PyEdit::flipped_faces, "flipped_faces() -> int: region faces whose normal now points "
           "against its rest normal")
      .def("evaluate", &PyEdit::evaluate, "evaluate() -> dict: the loss terms at the current parameters, no step "
           "(a log.jsonl line)")
      .def("summary", &PyEdit::summary, "summary() -> dict: log.jsonl's final line for the state reached (losses, "
           "handle error, flipped and region faces, partial)")
      .def("save", &PyEdit::save, py::arg("folder"), py::arg("renders") = true, py::arg("report") = true)
      .def("_face_matrices", &PyEdit::face_matrices, py::arg("which"));

  m.def("_arap", &arap, py::arg("spec"), py::arg("overrides"), py::arg("V"), py::arg("F"), py::arg("method"),
        py::arg("iterations"), py::arg("tolerance"));
  m.def("_operators", &operators, py::arg("V"), py::arg("F"), "The native operators (use dragd3d.operators).");
  m.def("_metrics", &metrics, py::arg("rest"), py::arg("result"), py::arg("F"), py::arg("spec"),
        py::arg("self_intersections"));

  bind_torch(m);
}
