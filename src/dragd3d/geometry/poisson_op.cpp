#include "dragd3d/geometry/poisson_op.h"

#include <torch/custom_class.h>
#include <torch/torch.h>

#include "dragd3d/core/check.h"

namespace dragd3d {

namespace {

// Holds the solver for backward; autograd's SavedVariable only stores tensors.
struct SolverHolder : torch::CustomClassHolder {
  std::shared_ptr<const PoissonSolver> solver;
};
// IValue can only carry registered custom classes.
const auto kSolverHolderRegistration = torch::class_<SolverHolder>("dragd3d", "PoissonSolverHolder");

class PoissonSolveFunction : public torch::autograd::Function<PoissonSolveFunction> {
 public:
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, torch::Tensor M,
                               const std::shared_ptr<const PoissonSolver>& solver) {
    const torch::Tensor Mc = M.contiguous();
    torch::Tensor out = torch::empty({solver->num_vertices(), 3}, M.options());
    solver->solve(Mc.data_ptr<double>(), out.data_ptr<double>());
    ctx->saved_data["V"] = out.clone();
    auto holder = c10::make_intrusive<SolverHolder>();
    holder->solver = solver;
    ctx->saved_data["solver"] = c10::IValue(holder);
    return out;
  }

  static torch::autograd::tensor_list backward(torch::autograd::AutogradContext* ctx,
                                               torch::autograd::tensor_list grad_outputs) {
    const auto holder = ctx->saved_data["solver"].toCustomClass<SolverHolder>();
    const torch::Tensor V = ctx->saved_data["V"].toTensor();
    const torch::Tensor g = grad_outputs[0].to(torch::kFloat64).contiguous();
    torch::Tensor out = torch::empty({holder->solver->num_faces(), 3, 3}, g.options());
    holder->solver->solve_adjoint(g.data_ptr<double>(), V.data_ptr<double>(), out.data_ptr<double>());
    return {out, torch::Tensor()};
  }
};

}  // namespace

at::Tensor poisson_solve(const std::shared_ptr<const PoissonSolver>& solver, const at::Tensor& M) {
  DRAGD3D_CHECK(solver != nullptr, "poisson_solve: solver is null");
  DRAGD3D_CHECK(M.defined() && M.dim() == 3 && M.size(0) == solver->num_faces() && M.size(1) == 3 && M.size(2) == 3,
                "poisson_solve: M must have shape [{}, 3, 3], got {}", solver->num_faces(),
                M.defined() ? fmt::format("{}", fmt::join(M.sizes(), ", ")) : std::string("undefined"));
  DRAGD3D_CHECK(M.scalar_type() == torch::kFloat64, "poisson_solve: M must be float64, got {}",
                std::string(c10::toString(M.scalar_type())));
  if (!M.device().is_cpu()) return PoissonSolveFunction::apply(M.cpu(), solver).to(M.device());
  return PoissonSolveFunction::apply(M, solver);
}

}  // namespace dragd3d
