// `dragd3d edit SPEC`: runs one DragD3D edit from an edit specification (DESIGN §3) and writes
// the deformed mesh (input format, vertex order, UVs and materials kept), log.jsonl (one line per
// iteration, then a final summary line), spec.resolved.json (every default filled in) and
// the images and report.html of edit_outputs.h (previews, frames, edit.mp4, before/after) into the
// output folder. Flags override the specification (as one JSON object of the spec's keys, merged
// into it before parsing: job/edit_job.h). Ctrl-C (or SIGTERM) stops within a second or two, also
// inside one long iteration (core/interrupt.h: between network blocks and render passes), and
// writes the last complete iteration's result, marked partial (exit code 130, 143 for SIGTERM).
// The loop itself is the library's EditJob.
//
// With prior "dds" (default) or "sds" the model (a diffusers folder, or an id found in the local
// Hugging Face cache; never downloaded) is loaded before anything is written, so a wrong path or
// dtype fails without leaving files; "none" is the geometry-only edit.
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <filesystem>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "command.h"
#include "dragd3d/core/check.h"
#include "dragd3d/core/interrupt.h"
#include "dragd3d/core/log.h"
#include "dragd3d/deform/edit.h"
#include "dragd3d/deform/edit_spec.h"
#include "dragd3d/job/edit_job.h"
#include "dragd3d/render/render_backend.h"

namespace dragd3d::app {
namespace {

using nlohmann::json;

struct EditArgs {
  std::string spec;
  std::string prior, out, boundary, mode, device, reg_norm, parameterisation, view_sampling, optimiser;
  std::string model, negative, dtype, render_backend, rasterizer, model_config, tokenizer, prediction;
  std::vector<double> weld;  // --weld [EPS]: empty when given without a value
  bool no_weld = false;
  int iterations = 0, preview_every = 0, frame_every = 0, views = 0, res = 0;
  double guidance_scale = 0, grad_scale = 0, prior_weight = 0;
  std::vector<double> t_range;
  bool vae_checkpointing = false, no_texture = false, no_regulariser = false, no_fold_guard = false;
  long long seed = 0;
  bool quiet = false;
  bool no_renders = false, no_report = false;
  CLI::Option *o_prior = nullptr, *o_iterations = nullptr, *o_out = nullptr, *o_seed = nullptr,
              *o_boundary = nullptr, *o_mode = nullptr, *o_device = nullptr, *o_reg_norm = nullptr;
  CLI::Option *o_preview_every = nullptr, *o_frame_every = nullptr;
  CLI::Option *o_model = nullptr, *o_negative = nullptr, *o_dtype = nullptr, *o_views = nullptr, *o_res = nullptr,
              *o_guidance_scale = nullptr, *o_grad_scale = nullptr, *o_prior_weight = nullptr, *o_t_range = nullptr,
              *o_vae_checkpointing = nullptr;
  CLI::Option *o_model_config = nullptr, *o_tokenizer = nullptr, *o_prediction = nullptr, *o_weld = nullptr,
              *o_no_weld = nullptr;
  CLI::Option *o_optimiser = nullptr, *o_render_backend = nullptr, *o_rasterizer = nullptr;
  CLI::Option *o_parameterisation = nullptr, *o_view_sampling = nullptr, *o_no_texture = nullptr,
              *o_no_regulariser = nullptr, *o_no_fold_guard = nullptr;
};

// The flags given, as the specification's own keys (one JSON object merged into the spec).
json flag_overrides(const EditArgs& a) {
  json o = json::object();
  if (a.o_prior->count()) o["prior"] = a.prior;
  if (a.o_iterations->count()) o["iterations"] = a.iterations;
  if (a.o_out->count()) o["output"] = a.out;
  if (a.o_seed->count()) {
    DRAGD3D_CHECK(a.seed >= 0, "--seed = {} must be >= 0", a.seed);
    o["seed"] = a.seed;
  }
  if (a.o_boundary->count()) {
    DRAGD3D_CHECK(a.boundary == "soft" || a.boundary == "hard", "--boundary = \"{}\": expected soft or hard", a.boundary);
    o["boundary"] = a.boundary;
  }
  if (a.o_mode->count()) {
    parse_deform_mode(a.mode, "--mode");  // the flag's own message
    o["mode"] = a.mode;
  }
  if (a.o_device->count()) o["device"] = a.device;
  if (a.o_reg_norm->count()) {
    parse_reg_norm(a.reg_norm, "--reg-norm");
    o["reg_norm"] = a.reg_norm;
  }
  if (a.o_preview_every->count()) o["preview_every"] = a.preview_every;
  if (a.o_frame_every->count()) o["frame_every"] = a.frame_every;
  if (a.o_model->count()) o["model"] = a.model;
  // Paths given on the command line are relative to the current folder (the spec's own to its folder).
  if (a.o_model_config->count()) o["model_config"] = std::filesystem::absolute(a.model_config).string();
  if (a.o_tokenizer->count()) o["tokenizer"] = std::filesystem::absolute(a.tokenizer).string();
  if (a.o_prediction->count()) o["prediction"] = a.prediction;
  DRAGD3D_CHECK(!(a.o_weld->count() && a.o_no_weld->count()), "--weld and --no-weld: give one of them");
  if (a.o_weld->count()) o["weld"] = a.weld.empty() ? json(true) : json(a.weld[0]);
  if (a.o_no_weld->count()) o["weld"] = false;
  if (a.o_negative->count()) o["negative_prompt"] = a.negative;
  if (a.o_dtype->count()) o["dtype"] = a.dtype;
  if (a.o_views->count()) o["views"] = a.views;
  if (a.o_res->count()) o["resolution"] = a.res;
  if (a.o_guidance_scale->count()) o["guidance_scale"] = a.guidance_scale;
  if (a.o_grad_scale->count()) o["grad_scale"] = a.grad_scale;
  if (a.o_prior_weight->count()) o["weights"]["prior"] = a.prior_weight;
  if (a.o_t_range->count()) o["t_range"] = a.t_range;
  if (a.o_vae_checkpointing->count()) o["vae_checkpointing"] = a.vae_checkpointing;
  if (a.o_render_backend->count()) {
    parse_render_backend(a.render_backend, "--render-backend");
    o["render_backend"] = a.render_backend;
  }
  if (a.o_rasterizer->count()) {
    parse_rasterizer(a.rasterizer, "--rasterizer");
    o["rasterizer"] = a.rasterizer;
  }
  if (a.o_parameterisation->count()) {
    parse_parameterisation(a.parameterisation);
    o["parameterisation"] = a.parameterisation;
  }
  if (a.o_view_sampling->count()) {
    DRAGD3D_CHECK(a.view_sampling == "random" || a.view_sampling == "fixed",
                  "--view-sampling = \"{}\": expected random or fixed", a.view_sampling);
    o["view_sampling"] = a.view_sampling;
  }
  if (a.o_optimiser->count()) {
    parse_optimiser(a.optimiser, "--optimiser");
    o["optimiser"] = a.optimiser;
  }
  if (a.o_no_texture->count()) o["texture"] = false;
  if (a.o_no_regulariser->count()) o["regulariser"] = false;
  if (a.o_no_fold_guard->count()) o["fold_guard"] = false;
  return o;
}

class Progress {
 public:
  Progress(int total, bool quiet) : total_(total), quiet_(quiet), tty_(stdout_is_tty()) {}
  void update(const LossTerms& t, bool force = false) {
    if (quiet_) return;
    const auto now = std::chrono::steady_clock::now();
    const double since = std::chrono::duration<double>(now - last_).count();
    const int done = static_cast<int>(t.iteration) + 1;
    if (!force && since < (tty_ ? 0.1 : 1.0) && done != total_) return;
    last_ = now;
    const double elapsed = std::chrono::duration<double>(now - start_).count();
    const double rate = elapsed > 0 ? done / elapsed : 0.0;
    if (tty_) {
      const int width = 30, filled = static_cast<int>(width * static_cast<double>(done) / total_);
      std::printf("\r[%s%s] %d/%d  loss %.4g  handle error %.3g%%  %.0f it/s ", std::string(filled, '#').c_str(),
                  std::string(width - filled, '.').c_str(), done, total_, t.total, t.max_handle_error_pct, rate);
    } else {
      std::printf("iteration %d/%d  loss %.6g  max handle error %.4g (%.3g%% of diagonal)  %.0f it/s\n", done, total_,
                  t.total, t.max_handle_error, t.max_handle_error_pct, rate);
    }
    std::fflush(stdout);
  }
  void finish() {
    if (!quiet_ && tty_) std::printf("\n");
  }
  double seconds() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  }

 private:
  int total_;
  bool quiet_, tty_;
  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now(), last_{};
};

int run_edit(const EditArgs& a) {
  if (a.quiet) log::set_verbosity(0);  // the library's info lines too (adaptive threads, ...)
  const bool quiet = a.quiet || spdlog::get_level() > spdlog::level::info;
  const EditSpec spec = load_edit_spec(a.spec, flag_overrides(a));
  EditJobOptions options;
  options.renders = !a.no_renders;
  options.report = !a.no_report;
  options.quiet = quiet;
  if (!quiet)
    options.info = [](const std::string& line) {
      std::printf("%s\n", line.c_str());
      std::fflush(stdout);
    };
  EditJob job(spec, options);
  const Edit& edit = job.edit();
  if (!quiet)
    std::printf("dragd3d edit: %s, %d vertices, %d faces; region %lld faces (%zu boundary vertices), %zu handle(s), "
                "%d iterations\n",
                spec.mesh.filename().string().c_str(), job.mesh().num_vertices(), job.mesh().num_faces(),
                static_cast<long long>(edit.roi().F.rows()), edit.roi().boundary_vertices.size(),
                job.resolved().handles.size(), spec.iterations);

  // From here a signal stops the run (the partial result is written) instead of ending the process.
  InterruptHandledScope handled;

  Progress progress(spec.iterations, quiet);
  EditJobHooks hooks;
  hooks.on_iteration = [&](Edit&, const LossTerms& t, const json&) { progress.update(t); };
  hooks.cancelled = [] { return interrupt_requested(); };
  const EditJobResult r = job.run(hooks);
  progress.finish();
  if (!quiet)
    std::printf("%s after %lld iterations (%.1f s): max handle error %.4g (%.3g%% of the bounding-box diagonal), "
                "%d flipped face(s)\nwrote %s\n",
                r.partial ? "interrupted" : "done", static_cast<long long>(r.iterations_done), progress.seconds(),
                r.final_terms.max_handle_error, r.final_terms.max_handle_error_pct, r.flipped_faces,
                spec.output.string().c_str());
  return r.partial ? 128 + (interrupt_signal() > 0 ? interrupt_signal() : SIGINT) : 0;
}

const Registrar register_edit(10, [](CLI::App& parent) {
  auto args = std::make_shared<EditArgs>();
  CLI::App* sub = parent.add_subcommand(
      "edit", "Run a DragD3D edit from an edit specification (JSON, see README); flags override the spec");
  sub->add_option("spec", args->spec, "The edit specification (JSON; paths inside are relative to it)")->required();
  args->o_prior = sub->add_option("--prior", args->prior,
                                  "dds | sds | none: the diffusion prior (Delta Denoising Score, Score "
                                  "Distillation Sampling) or a geometry-only edit (default: the spec's, else dds)");
  args->o_model = sub->add_option("--model", args->model,
                                  "Stable Diffusion weights: a diffusers folder on disk, or ORG/NAME found in the "
                                  "local Hugging Face cache; nothing is downloaded (default: the spec's, else "
                                  "stabilityai/stable-diffusion-2-1-base)");
  args->o_model_config = sub->add_option(
      "--model-config", args->model_config,
      "For a single-file --model: a folder with diffusers config files (unet/, vae/, text_encoder/, scheduler/; any "
      "SD diffusers folder) replacing the built-in presets (default: the spec's model_config, else none)");
  args->o_tokenizer = sub->add_option("--tokenizer", args->tokenizer,
                                      "Tokenizer folder for --model (default: the spec's, else the model's own, or a "
                                      "tokenizer/ folder beside a single file)");
  args->o_prediction = sub->add_option("--prediction", args->prediction,
                                       "epsilon | v: override the model's prediction type (default: the spec's, else "
                                       "the model's)");
  args->o_weld = sub->add_option("--weld", args->weld,
                                 "Weld coincident vertices before the edit, within EPS times the bounding-box diagonal "
                                 "(default EPS 1e-6); the output keeps the file's vertices and faces, coincident "
                                 "vertices moving together (docs/mesh.md \"Triangle soups\") (default: the spec's "
                                 "weld, else auto: a clear triangle soup is welded, with a warning)")
                     ->expected(0, 1)
                     ->type_name("[EPS]");
  args->o_no_weld = sub->add_flag("--no-weld", args->no_weld, "Never weld, not even a triangle soup");
  args->o_negative = sub->add_option("--negative", args->negative, "Negative prompt (default: the spec's, else \"\")");
  args->o_views = sub->add_option("--views", args->views, "Random cameras per iteration (default: the spec's, else 4)");
  args->o_res = sub->add_option("--res", args->res,
                                "Training render size, a multiple of the model's VAE factor, 8 for SD (default: the spec's, else 512)");
  args->o_guidance_scale = sub->add_option("--guidance-scale", args->guidance_scale,
                                           "Classifier-free guidance scale (default: the spec's, else 100)");
  args->o_grad_scale = sub->add_option("--grad-scale", args->grad_scale,
                                       "Scale of the DDS/SDS gradient (default: the spec's, else 2e-5)");
  args->o_t_range = sub->add_option("--t-range", args->t_range,
                                    "Timestep range as two fractions of the training steps, e.g. --t-range 0.02 "
                                    "0.98 (default: the spec's, else 0.02 0.98)")
                        ->expected(2);
  args->o_prior_weight = sub->add_option("--prior-weight", args->prior_weight,
                                         "Weight of the prior's gradient; 0 gives the geometry-only result "
                                         "(default: the spec's weights.prior, else 1)");
  args->o_dtype = sub->add_option("--dtype", args->dtype,
                                  "float32 | float16 | bfloat16: the network's dtype; half types need CUDA "
                                  "(default: the spec's, else float32)");
  args->o_vae_checkpointing = sub->add_flag("--vae-checkpointing", args->vae_checkpointing,
                                            "Save memory on small GPUs: recompute the VAE encoder during backward, "
                                            "one view at a time (slower)");
  args->o_render_backend = sub->add_option("--render-backend", args->render_backend,
                                           "auto | cpu | tensor: the prior's render operators after the rasteriser; "
                                           "tensor is the device-generic backend a GPU runs (default: the spec's, "
                                           "else auto: cpu on the CPU, tensor on a GPU)");
  args->o_rasterizer = sub->add_option("--rasterizer", args->rasterizer,
                                       "auto | cpu | cuda: the prior's rasteriser; cpu rasterises on the host next "
                                       "to a GPU (default: the spec's, else auto: the device's)");
  args->o_iterations =
      sub->add_option("--iterations", args->iterations, "Optimisation iterations (default: the spec's, else 2000)");
  args->o_out = sub->add_option("--out", args->out,
                                "Output folder, created if missing (default: the spec's output, else "
                                "out/<spec name> beside the spec)");
  args->o_seed = sub->add_option("--seed", args->seed, "Random seed (default: the spec's, else 0)");
  args->o_boundary = sub->add_option("--boundary", args->boundary,
                                     "soft | hard: the ROI boundary follows the reference's soft loss or is held "
                                     "fixed (default: the spec's, else soft)");
  args->o_mode = sub->add_option("--mode", args->mode,
                                 "default | stretch | rotation: the regulariser weights' table (default: the "
                                 "spec's, else default)");
  args->o_device = sub->add_option("--device", args->device,
                                   "cpu | cuda | cuda:N for the prior's network (and the renderer when built "
                                   "with CUDA) (default: the spec's, else cpu); the geometry runs on the CPU");
  args->o_reg_norm = sub->add_option("--reg-norm", args->reg_norm,
                                     "l2 | squared: the regulariser's norm (default: the spec's, else l2, the "
                                     "released code's)");
  args->o_optimiser = sub->add_option("--optimiser", args->optimiser,
                                      "adan_prox | adan: Adan with the exact proximal step of the non-smooth identity "
                                      "terms (converges), or the released code's Adan dynamics (the paper's "
                                      "reproduction; L_bd ends in a period-2 cycle) (default: the spec's, else adan_prox)");
  // The paper's ablations (§4 "Ablation Studies"); `--prior sds` and `--prior none` are the others.
  args->o_parameterisation = sub->add_option(
      "--parameterisation", args->parameterisation,
      "rotation_stretch | free | vertex: per-face rotation and stretch of the Jacobians (the paper's), a general "
      "matrix per face, or vertex displacements directly (the paper's \"w/o Jacobian\" ablation) (default: the "
      "spec's, else rotation_stretch)");
  args->o_view_sampling = sub->add_option("--view-sampling", args->view_sampling,
                                          "random | fixed: random cameras each iteration, or the same views evenly "
                                          "spaced from the front at elevation 0 (the paper's four-view ablation) "
                                          "(default: the spec's, else random)");
  args->o_no_texture = sub->add_flag("--no-texture", args->no_texture,
                                     "The prior's renders show base colours only (the paper's \"without texture\" "
                                     "ablation)");
  args->o_no_regulariser = sub->add_flag("--no-regulariser", args->no_regulariser,
                                         "No L_reg (the paper's regulariser ablation)");
  args->o_no_fold_guard = sub->add_flag("--no-fold-guard", args->no_fold_guard,
                                        "No fold guard (orientation barrier + fold-refusing step): the released "
                                        "code's model; with --optimiser adan its dynamics (docs/edit.md \"Folds\")");
  sub->add_flag("-q,--quiet", args->quiet, "No progress output (errors only)");
  args->o_preview_every = sub->add_option("--preview-every", args->preview_every,
                                          "Write previews/iter_N.png and preview.png every N iterations, 0: none "
                                          "(default: the spec's, else 100)");
  args->o_frame_every = sub->add_option("--frame-every", args->frame_every,
                                        "Write frames/frame_N.png every N iterations and edit.mp4 at the end when "
                                        "ffmpeg is on PATH, 0: none (default: the spec's, else 0)");
  // Plain flags (not CLI11's "!--no-x" form, whose help shows "--no-renders{false}").
  sub->add_flag("--no-renders", args->no_renders,
                "Write no images: no previews, frames, video, before.png / after.png / before_after.png "
                "(default: written)");
  sub->add_flag("--no-report", args->no_report, "Do not write report.html (default: written)");
  return std::pair<CLI::App*, Action>{sub, [args] { return run_edit(*args); }};
});

}  // namespace
}  // namespace dragd3d::app
