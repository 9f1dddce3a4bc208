// `dragd3d model-check --model PATH --case FILE`: runs the diffusion components on the inputs a
// golden case file holds and prints max|Δ|/max|golden| for every output it knows; exit 3 when an
// output is above its tolerance, 1 when the model or the case cannot be loaded.
#include <cstdio>
#include <memory>
#include <string>

#include "command.h"
#include "dragd3d/diffusion/model_check.h"
#include "dragd3d/diffusion/model_source.h"
#include "model_options.h"

namespace dragd3d::app {
namespace {

constexpr int kExitAboveTolerance = 3;

const Registrar register_model_check(60, [](CLI::App& parent) {
  struct Args {
    std::string model, case_file;
    ModelOptions options;
  };
  auto args = std::make_shared<Args>();
  CLI::App* sub = parent.add_subcommand(
      "model-check", "Compare the diffusion components with a golden case file (max|Δ|/max|golden| per output, "
                     "held to a tolerance scaled by the magnitudes that produced it; exit 3 above tolerance)");
  sub->add_option("--model", args->model,
                  "Diffusers model folder (or Hugging Face id in the local cache), or single-file checkpoint, the "
                  "case was made with; for tokenizer cases a tokenizer folder")
      ->required();
  add_model_options(sub, args->options);
  sub->add_option("--case", args->case_file, "Case file (cases/<kind>_*.safetensors or tokenizer_*.json)")->required();
  return std::make_pair(sub, Action([args]() {
    const auto results = check_case(ModelSource::open(args->model, args->options), args->case_file);
    int failed = 0;
    // scale: the largest term that produced the output over the output (docs/diffusion.md).
    std::printf("%-40s %12s %10s %8s\n", "output", "rel_error", "tolerance", "scale");
    for (const auto& r : results) {
      std::printf("%-40s %12.3e %10.2e %8.3g  %s\n", r.name.c_str(), r.rel_error, r.tolerance, r.scale,
                  r.passed() ? "ok" : "FAIL");
      if (!r.passed()) ++failed;
    }
    std::fflush(stdout);
    if (failed == 0) return 0;
    std::fprintf(stderr, "dragd3d: %s: %d of %zu outputs above tolerance\n", args->case_file.c_str(), failed,
                 results.size());
    return kExitAboveTolerance;
  }));
});

}  // namespace
}  // namespace dragd3d::app
