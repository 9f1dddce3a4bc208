// dragd3d.torch's native half: the Poisson solve, the face Jacobians and the renderer as
// functions of torch tensors with LibTorch's autograd (the library's own differentiable ops:
// geometry/poisson_op.h, render/renderer.h), returned to Python with their graphs. The one
// translation unit of the module that includes <torch/extension.h> (LibTorch's pybind11 casters).
#include <torch/extension.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "common.h"
#include "dragd3d/core/check.h"
#include "dragd3d/core/error.h"
#include "dragd3d/geometry/poisson.h"
#include "dragd3d/geometry/poisson_op.h"
#include "dragd3d/mesh/mesh.h"
#include "dragd3d/mesh/topology.h"
#include "dragd3d/render/renderer.h"

namespace dragd3d::python {

namespace {

void check_float(const at::Tensor& t, const char* name, const std::string& shape) {
  DRAGD3D_CHECK(t.defined(), "{}: expected a tensor of shape {}", name, shape);
  DRAGD3D_CHECK(t.scalar_type() == at::kFloat || t.scalar_type() == at::kDouble,
                "{}: expected a float32 or float64 tensor of shape {}, got {}", name, shape,
                std::string(c10::toString(t.scalar_type())));
}

std::string shape_of(const at::Tensor& t) {
  std::string s = "(";
  for (int64_t i = 0; i < t.dim(); ++i) s += (i ? ", " : "") + std::to_string(t.size(i));
  return s + (t.dim() == 1 ? ",)" : ")");
}

// What makes L singular, said in the solver's own terms (the library's message is about an edit's
// region): a vertex in no face, or a component whose translation nothing fixes.
void check_connected(const Eigen::MatrixXi& F, int n, const PoissonOptions& opt) {
  const std::vector<int> loose = unreferenced_vertices(F, n);
  DRAGD3D_CHECK(loose.empty(), "PoissonSolver: V[{}] is in no face of F ({} such vertices): L is singular there; "
                "drop them (keep = np.unique(F); V = V[keep]; F = np.searchsorted(keep, F))", loose[0], loose.size());
  const std::vector<int> label = vertex_components(F, n);
  const int components = n == 0 ? 0 : *std::max_element(label.begin(), label.end()) + 1;
  if (opt.boundary == BoundaryMode::Soft) {
    DRAGD3D_CHECK(components <= 1, "PoissonSolver: F has {} connected components (vertex 0 is in the first, vertex {} "
                  "in another): boundary=\"soft\" solves one; make one PoissonSolver per component, or use "
                  "boundary=\"hard\" with fixed vertices in each", components,
                  std::find_if(label.begin(), label.end(), [](int c) { return c != 0; }) - label.begin());
    return;
  }
  std::vector<char> anchored(static_cast<size_t>(components), 0);
  for (int a : opt.anchor_vertices)
    if (a >= 0 && a < n) anchored[static_cast<size_t>(label[static_cast<size_t>(a)])] = 1;
  const auto free = std::find(anchored.begin(), anchored.end(), 0);
  DRAGD3D_CHECK(free == anchored.end(), "PoissonSolver: boundary=\"hard\": a component of F (the one with vertex {}) "
                "has no fixed vertex, so nothing fixes its translation; add one of its vertices to fixed",
                std::find(label.begin(), label.end(), static_cast<int>(free - anchored.begin())) - label.begin());
}

// A prefactored Poisson solver (geometry/poisson.h) with the mesh's per-corner gradients, for
// face Jacobians as a tensor expression.
class TorchPoissonSolver {
 public:
  TorchPoissonSolver(py::handle V, py::handle F, const std::string& boundary, const std::optional<std::vector<int>>& fixed) {
    const Eigen::MatrixXd Vm = real_matrix(V, "V", 3);
    const Eigen::MatrixXi Fm = face_matrix(F, Vm.rows());
    PoissonOptions opt;
    DRAGD3D_CHECK(boundary == "soft" || boundary == "hard", "boundary = \"{}\": expected \"soft\" or \"hard\"", boundary);
    opt.boundary = boundary == "hard" ? BoundaryMode::Hard : BoundaryMode::Soft;
    if (fixed) opt.anchor_vertices = *fixed;
    check_connected(Fm, static_cast<int>(Vm.rows()), opt);
    module_call([&] {
      py::gil_scoped_release release;
      solver_ = std::make_shared<const PoissonSolver>(Vm, Fm, opt);
    }, false);
    const int64_t m = Fm.rows();
    F_ = torch::empty({m, 3}, torch::kInt64);
    grads_ = torch::zeros({m, 3, 3}, torch::kFloat64);  // [face, corner, component]
    auto f = F_.accessor<int64_t, 2>();
    auto g = grads_.accessor<double, 3>();
    const SparseMatrixd& G = solver_->gradient();  // row 3f + component, column vertex
    for (int64_t i = 0; i < m; ++i)
      for (int k = 0; k < 3; ++k) f[i][k] = Fm(i, k);
    for (int col = 0; col < G.outerSize(); ++col)
      for (SparseMatrixd::InnerIterator it(G, col); it; ++it) {
        const int64_t face = it.row() / 3, comp = it.row() % 3;
        for (int k = 0; k < 3; ++k)
          if (Fm(face, k) == it.col()) g[face][k][comp] += it.value();
      }
  }

  at::Tensor solve(const at::Tensor& J) const {
    const std::string shape = fmt::format("({}, 3, 3)", solver_->num_faces());
    check_float(J, "J", shape);
    DRAGD3D_CHECK(J.dim() == 3 && J.size(0) == solver_->num_faces() && J.size(1) == 3 && J.size(2) == 3,
                  "J: expected shape {}, got {}", shape, shape_of(J));
    py::gil_scoped_release release;
    return poisson_solve(solver_, J.to(at::kDouble)).to(J.scalar_type());
  }

  at::Tensor jacobians(const at::Tensor& V) const {
    const std::string shape = fmt::format("({}, 3)", solver_->num_vertices());
    check_float(V, "V", shape);
    DRAGD3D_CHECK(V.dim() == 2 && V.size(0) == solver_->num_vertices() && V.size(1) == 3, "V: expected shape {}, got {}",
                  shape, shape_of(V));
    DRAGD3D_CHECK(V.device().is_cpu(), "V: expected a CPU tensor, got one on {}", V.device().str());
    py::gil_scoped_release release;
    // J_f[r][c] = Σ_k V[F(f, k)][r] · g_fk[c]: row r is the gradient of coordinate r.
    const at::Tensor corners = V.index_select(0, F_.view({-1})).view({-1, 3, 3});  // [m, corner, r]
    return at::einsum("mkr,mkc->mrc", {corners, grads_.to(V.scalar_type())});
  }

  int num_vertices() const { return solver_->num_vertices(); }
  int num_faces() const { return solver_->num_faces(); }
  at::Tensor rest_jacobians() const {
    const JacobianStack& J = solver_->rest_jacobians();
    return torch::from_blob(const_cast<double*>(J.data()), {J.rows() / 3, 3, 3}, torch::kFloat64).clone();
  }
  at::Tensor solve_raw(const at::Tensor& b) const {
    DRAGD3D_CHECK(b.dim() == 2 && b.size(0) == solver_->num_vertices() && b.size(1) == 3 && b.scalar_type() == at::kDouble,
                  "b: expected a float64 tensor of shape ({}, 3), got {}", solver_->num_vertices(), shape_of(b));
    const at::Tensor bc = b.contiguous();
    Eigen::MatrixXd B(bc.size(0), 3);
    const double* p = bc.data_ptr<double>();
    for (Eigen::Index i = 0; i < B.rows(); ++i)
      for (int k = 0; k < 3; ++k) B(i, k) = p[i * 3 + k];
    Eigen::MatrixXd X;
    {
      py::gil_scoped_release release;
      X = solver_->solve_raw(B);
    }
    at::Tensor out = torch::empty({X.rows(), 3}, torch::kFloat64);
    double* q = out.data_ptr<double>();
    for (Eigen::Index i = 0; i < X.rows(); ++i)
      for (int k = 0; k < 3; ++k) q[i * 3 + k] = X(i, k);
    return out;
  }

 private:
  std::shared_ptr<const PoissonSolver> solver_;
  at::Tensor F_, grads_;
};

at::Tensor render_tensor(const at::Tensor& V, py::handle F, const std::vector<Camera>& cameras,
                         const std::optional<at::Tensor>& uv, py::handle fuv, const std::optional<at::Tensor>& texture,
                         const std::optional<at::Tensor>& face_albedo, const Mesh* materials,
                         const std::vector<double>& background, double light_power, double ambient, bool antialias,
                         bool srgb, bool smooth_normals, bool two_sided_lighting) {
  check_float(V, "V", "(n, 3)");
  DRAGD3D_CHECK(V.dim() == 2 && V.size(1) == 3, "V: expected shape (n, 3), got {}", shape_of(V));
  DRAGD3D_CHECK(background.size() == 3, "background: expected 3 numbers (sRGB in [0, 1]), got {}", background.size());
  const Eigen::MatrixXi Fm = face_matrix(F, V.size(0));
  const at::Tensor Vd = V.detach().to(at::kDouble).contiguous().cpu();
  Eigen::MatrixXd Ve(Vd.size(0), 3);
  for (Eigen::Index i = 0; i < Ve.rows(); ++i)
    for (int k = 0; k < 3; ++k) {
      Ve(i, k) = Vd.data_ptr<double>()[i * 3 + k];
      DRAGD3D_CHECK(std::isfinite(Ve(i, k)), "V[{}, {}] = {} is not finite", i, k, Ve(i, k));
    }
  RenderOptions opt;
  opt.background = {background[0], background[1], background[2]};
  opt.light_power = light_power;
  opt.ambient = ambient;
  opt.antialias = antialias;
  opt.srgb = srgb;
  opt.smooth_normals = smooth_normals;
  opt.two_sided_lighting = two_sided_lighting;
  RenderMesh mesh;
  if (materials) {
    // The prior's albedo of the Mesh (every material's texture, Kd, vertex colours), at V.
    DRAGD3D_CHECK(materials->num_vertices() == Ve.rows() && materials->F == Fm,
                  "mesh: its {} vertices and {} faces must be V's and F's ({} and {})", materials->num_vertices(),
                  materials->num_faces(), Ve.rows(), Fm.rows());
    DRAGD3D_CHECK(!uv && fuv.is_none() && !texture && !face_albedo,
                  "mesh: give either a Mesh's materials or uv / fuv / texture / face_albedo, not both");
    Mesh m = *materials;
    m.V = Ve;
    mesh = module_call([&] { return make_render_mesh(m, Normalisation{}, V.scalar_type()); }, false).with_positions(V);
  } else {
    mesh = make_render_mesh(Ve, Fm, V.scalar_type()).with_positions(V);
  }
  if (uv || !fuv.is_none() || texture) {
    DRAGD3D_CHECK(uv && !fuv.is_none() && texture, "uv, fuv and texture: give all three or none");
    const int64_t m = Fm.rows();
    check_float(*uv, "uv", "(t, 2)");
    DRAGD3D_CHECK(uv->dim() == 2 && uv->size(1) == 2, "uv: expected shape (t, 2), got {}", shape_of(*uv));
    check_float(*texture, "texture", "(H, W, 3)");
    DRAGD3D_CHECK(texture->dim() == 3 && texture->size(2) == 3, "texture: expected shape (H, W, 3), got {}",
                  shape_of(*texture));
    const Eigen::MatrixXi FUV = index_matrix(fuv, "fuv", 3, uv->size(0), fmt::format("uv has {} rows", uv->size(0)));
    DRAGD3D_CHECK(FUV.rows() == m, "fuv: expected shape ({}, 3), got ({}, 3)", m, FUV.rows());
    at::Tensor fuv_t = torch::empty({m, 3}, torch::kInt64);
    for (int64_t i = 0; i < m; ++i)
      for (int k = 0; k < 3; ++k) fuv_t[i][k] = FUV(i, k);
    mesh.UV = uv->to(V.scalar_type());
    mesh.FUV = fuv_t;
    mesh.texture = texture->to(V.scalar_type());
  }
  if (face_albedo) {
    check_float(*face_albedo, "face_albedo", "(m, 3)");
    DRAGD3D_CHECK(face_albedo->dim() == 2 && face_albedo->size(0) == Fm.rows() && face_albedo->size(1) == 3,
                  "face_albedo: expected shape ({}, 3), got {}", Fm.rows(), shape_of(*face_albedo));
    mesh.face_albedo = face_albedo->to(V.scalar_type());
  }
  return module_call([&] {
    py::gil_scoped_release release;
    return render(mesh, cameras, opt);
  }, false);
}

}  // namespace

void bind_torch(py::module_& m) {
  m.attr("_torch_version") = TORCH_VERSION;
  py::class_<TorchPoissonSolver>(m, "_PoissonSolver", "The native Poisson solver (use dragd3d.torch.PoissonSolver).")
      .def(py::init<py::handle, py::handle, const std::string&, const std::optional<std::vector<int>>&>(), py::arg("V"),
           py::arg("F"), py::arg("boundary") = "soft", py::arg("fixed") = py::none())
      .def("solve", &TorchPoissonSolver::solve, py::arg("J"))
      .def("jacobians", &TorchPoissonSolver::jacobians, py::arg("V"))
      .def("rest_jacobians", &TorchPoissonSolver::rest_jacobians)
      .def("solve_raw", &TorchPoissonSolver::solve_raw, py::arg("b"))
      .def_property_readonly("num_vertices", &TorchPoissonSolver::num_vertices)
      .def_property_readonly("num_faces", &TorchPoissonSolver::num_faces);
  m.def("_render", &render_tensor, py::arg("V"), py::arg("F"), py::arg("cameras"), py::arg("uv"), py::arg("fuv"),
        py::arg("texture"), py::arg("face_albedo"), py::arg("mesh"), py::arg("background"), py::arg("light_power"), py::arg("ambient"),
        py::arg("antialias"), py::arg("srgb"), py::arg("smooth_normals"), py::arg("two_sided_lighting"));
}

}  // namespace dragd3d::python
