// `dragd3d edit SPEC`: runs one DragD3D edit from an edit specification (DESIGN §3) and writes
// the deformed mesh (input format, vertex order, UVs and materials kept), log.jsonl (one line per
// iteration, then a final summary line), spec.resolved.json (every default filled in) and
// the images and report.html of edit_outputs.h (previews, frames, edit.mp4, before/after) into the
// output folder. Flags override the specification. Ctrl-C stops after the current iteration
// and writes the current result, marked partial (exit code 130).
//
// With prior "dds" (default) or "sds" the model (a diffusers folder, or an id found in the local
// Hugging Face cache; never downloaded) is loaded before anything is written, so a wrong path or
// dtype fails without leaving files; "none" is the geometry-only edit.
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include <c10/util/Exception.h>

#include "command.h"
#include "edit_outputs.h"
#include "dragd3d/core/atomic_file.h"
#include "dragd3d/core/check.h"
#include "dragd3d/core/log.h"
#include "dragd3d/deform/diffusion_prior.h"
#include "dragd3d/deform/edit.h"
#include "dragd3d/deform/edit_spec.h"
#include "dragd3d/diffusion/model_dir.h"
#include "dragd3d/mesh/mesh_io.h"

namespace dragd3d::app {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

std::atomic<bool> g_interrupted{false};
extern "C" void on_sigint(int) { g_interrupted.store(true); }

struct EditArgs {
  std::string spec;
  std::string prior, out, boundary, mode, device, reg_norm;
  std::string model, negative, dtype;
  int iterations = 0, preview_every = 0, frame_every = 0, views = 0, res = 0;
  double guidance_scale = 0, grad_scale = 0, prior_weight = 0;
  std::vector<double> t_range;
  bool vae_checkpointing = false;
  long long seed = 0;
  bool quiet = false;
  bool renders = true, report = true;
  CLI::Option *o_prior = nullptr, *o_iterations = nullptr, *o_out = nullptr, *o_seed = nullptr,
              *o_boundary = nullptr, *o_mode = nullptr, *o_device = nullptr, *o_reg_norm = nullptr;
  CLI::Option *o_preview_every = nullptr, *o_frame_every = nullptr;
  CLI::Option *o_model = nullptr, *o_negative = nullptr, *o_dtype = nullptr, *o_views = nullptr, *o_res = nullptr,
              *o_guidance_scale = nullptr, *o_grad_scale = nullptr, *o_prior_weight = nullptr, *o_t_range = nullptr,
              *o_vae_checkpointing = nullptr;
};

// Removes what a failed run wrote: every file that appeared in the output folder after the
// snapshot (temporary files, the mesh and its companions, the specification) and the folders it
// created.
struct Cleanup {
  fs::path dir;
  std::set<fs::path> before;
  std::vector<fs::path> created_dirs;  // deepest last
  bool armed = true;
  void snapshot(const fs::path& d) {
    dir = d;
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(d, ec)) before.insert(e.path());
  }
  ~Cleanup() {
    if (!armed || dir.empty()) return;
    std::error_code ec;
    std::vector<fs::path> added;
    for (const auto& e : fs::directory_iterator(dir, ec))
      if (!before.count(e.path()) && e.is_regular_file(ec)) added.push_back(e.path());
    for (const auto& f : added) fs::remove(f, ec);
    for (auto it = created_dirs.rbegin(); it != created_dirs.rend(); ++it)
      if (fs::is_empty(*it, ec)) fs::remove(*it, ec);
  }
};

std::vector<fs::path> create_folders(const fs::path& out) {
  std::vector<fs::path> missing;
  std::error_code ec;
  for (fs::path p = fs::absolute(out); !p.empty() && !fs::exists(p, ec); p = p.parent_path()) missing.push_back(p);
  fs::create_directories(out, ec);
  DRAGD3D_CHECK_AS(IoError, !ec, "output = {}: cannot create the folder ({})", out.string(), ec.message());
  return {missing.rbegin(), missing.rend()};
}

json log_line(const LossTerms& t, const DiffusionPrior* prior = nullptr) {
  json line{{"iteration", t.iteration},
              {"loss", t.total},
              {"user", t.user},
              {"reg", t.reg},
              {"boundary", t.boundary},
              {"prior", t.prior},
              {"max_handle_error", t.max_handle_error},
              {"max_handle_error_pct", t.max_handle_error_pct},
              {"lr", t.learning_rate},
              {"ms", t.milliseconds}};
  const StageTimes& st = t.stages;
  json stages{{"poisson", st.poisson}, {"backward", st.backward}, {"optimiser", st.optimiser}};
  if (prior) {
    stages["render"] = st.render;
    stages["vae_encode"] = st.vae_encode;
    stages["unet"] = st.unet;
    line["prior_grad_norm"] = prior->last().grad_norm;
    line["unet_batch"] = prior->last().unet_batch;
    line["timesteps"] = prior->last().timesteps;
  }
  line["stages"] = stages;
  return line;
}

bool is_out_of_memory(const std::string& what) {
  for (const char* m : {"out of memory", "not enough memory", "can't allocate memory", "Cannot allocate memory"})
    if (what.find(m) != std::string::npos) return true;
  return false;
}

// The prior's settings from the specification (model resolved on disk, never downloaded).
std::unique_ptr<DiffusionPrior> make_prior(const EditSpec& spec, const Mesh& mesh, const Normalisation& n,
                                           bool quiet) {
  DiffusionPriorSettings ps;
  try {
    ps.model_dir = resolve_model_dir(spec.model);
  } catch (const ModelLoadError& e) {
    throw ModelLoadError(fmt::format("{}: {}", spec.name, e.what()));
  }
  ps.prompt = spec.prompt;
  ps.negative_prompt = spec.negative_prompt;
  ps.guidance.mode = parse_score_distillation(spec.prior);
  ps.guidance.guidance_scale = spec.guidance_scale;
  ps.guidance.grad_scale = spec.grad_scale;
  ps.guidance.t_min = spec.t_min;
  ps.guidance.t_max = spec.t_max;
  ps.weight = spec.weight_prior;
  ps.views = spec.views;
  ps.resolution = spec.resolution;
  ps.front_azimuth_deg = spec.front_azimuth_deg;
  ps.device = spec.device;
  ps.dtype = spec.dtype;
  ps.vae_checkpointing = spec.vae_checkpointing;
  ps.seed = spec.seed;
  try {  // dtype against device etc., before the (slow) load; the message names the spec
    DiffusionPrior::check_settings(ps);
  } catch (const InvalidInput& e) {
    throw InvalidInput(fmt::format("{}: {}", spec.name, e.what()));
  }
  if (!quiet) {
    const std::string where = ps.model_dir.string() == spec.model ? "" : " from " + ps.model_dir.string();
    std::printf("loading %s%s (%s, %s)\n", spec.model.c_str(), where.c_str(), spec.device.c_str(), spec.dtype.c_str());
    std::fflush(stdout);
  }
  return std::make_unique<DiffusionPrior>(mesh, n, ps);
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
  const bool quiet = a.quiet || spdlog::get_level() > spdlog::level::info;
  EditSpec spec = parse_edit_spec(a.spec);
  if (a.o_prior->count()) spec.prior = a.prior;
  if (a.o_iterations->count()) spec.iterations = a.iterations;
  if (a.o_out->count()) spec.output = fs::path(a.out).lexically_normal();
  if (a.o_seed->count()) {
    DRAGD3D_CHECK(a.seed >= 0, "--seed = {} must be >= 0", a.seed);
    spec.seed = static_cast<std::uint64_t>(a.seed);
  }
  if (a.o_boundary->count()) {
    DRAGD3D_CHECK(a.boundary == "soft" || a.boundary == "hard", "--boundary = \"{}\": expected soft or hard", a.boundary);
    spec.boundary = a.boundary == "hard" ? BoundaryMode::Hard : BoundaryMode::Soft;
  }
  if (a.o_mode->count()) spec.mode = spec.weights.mode = parse_deform_mode(a.mode, "--mode");
  if (a.o_device->count()) spec.device = a.device;
  if (a.o_reg_norm->count()) spec.reg_norm = parse_reg_norm(a.reg_norm, "--reg-norm");
  if (a.o_preview_every->count()) spec.preview_every = a.preview_every;
  if (a.o_frame_every->count()) spec.frame_every = a.frame_every;
  if (a.o_model->count()) spec.model = a.model;
  if (a.o_negative->count()) spec.negative_prompt = a.negative;
  if (a.o_dtype->count()) spec.dtype = a.dtype;
  if (a.o_views->count()) spec.views = a.views;
  if (a.o_res->count()) spec.resolution = a.res;
  if (a.o_guidance_scale->count()) spec.guidance_scale = a.guidance_scale;
  if (a.o_grad_scale->count()) spec.grad_scale = a.grad_scale;
  if (a.o_prior_weight->count()) spec.weight_prior = a.prior_weight;
  if (a.o_t_range->count()) spec.t_min = a.t_range.at(0), spec.t_max = a.t_range.at(1);
  if (a.o_vae_checkpointing->count()) spec.vae_checkpointing = a.vae_checkpointing;
  validate_edit_spec(spec);
  check_output_folder(spec.output);

  const Mesh mesh = read_mesh(spec.mesh);
  const ResolvedEdit resolved = resolve_edit_spec(spec, mesh);
  const json resolved_json = resolved_spec_json(spec, resolved);
  std::unique_ptr<DiffusionPrior> prior;
  EditSettings settings = resolved.settings;
  if (spec.prior != "none") {
    prior = make_prior(spec, mesh, settings.normalisation, quiet);
    settings.prior = prior->term();
  }
  Edit edit(mesh.V, mesh.F, settings);
  if (!quiet)
    std::printf("dragd3d edit: %s, %d vertices, %d faces; region %lld faces (%zu boundary vertices), %zu handle(s), "
                "%d iterations\n",
                spec.mesh.filename().string().c_str(), mesh.num_vertices(), mesh.num_faces(),
                static_cast<long long>(edit.roi().F.rows()), edit.roi().boundary_vertices.size(),
                resolved.handles.size(), spec.iterations);

  Cleanup cleanup;
  cleanup.created_dirs = create_folders(spec.output);
  cleanup.snapshot(spec.output);
  const fs::path log_path = spec.output / "log.jsonl";
  const fs::path log_tmp = temporary_path_for(log_path);
  std::ofstream log(log_tmp, std::ios::binary);
  DRAGD3D_CHECK_AS(IoError, log.good(), "{}: cannot write", log_path.string());

  g_interrupted.store(false);
  auto previous = std::signal(SIGINT, on_sigint);
  struct Restore {
    void (*handler)(int);
    ~Restore() { std::signal(SIGINT, handler); }
  } restore{previous == SIG_ERR ? SIG_DFL : previous};

  EditOutputOptions output_options;
  output_options.preview_every = spec.preview_every;
  output_options.frame_every = spec.frame_every;
  output_options.renders = a.renders;
  output_options.report = a.report;
  output_options.quiet = quiet;
  EditOutputs outputs(spec.output, mesh, spec, resolved, edit, output_options);

  Progress progress(spec.iterations, quiet);
  bool partial = false;
  for (int it = 0; it < spec.iterations; ++it) {
    LossTerms t;
    try {
      t = edit.step();
    } catch (const c10::Error& e) {
      const std::string what = e.what_without_backtrace();
      if (is_out_of_memory(what))
        throw Error(fmt::format(
            "iteration {}: out of memory on {} ({} views at {}²); try --vae-checkpointing, fewer --views, a smaller "
            "--res, or --dtype float16 / bfloat16 on CUDA",
            it, spec.device, spec.views, spec.resolution));
      throw Error(fmt::format("iteration {}: {}", it, what.substr(0, what.find('\n'))));
    }
    DRAGD3D_CHECK_AS(SolverError, std::isfinite(t.total),
                     "iteration {}: the loss is not finite (try a smaller learning_rate)", it);
    const json line = log_line(t, prior.get());
    log << line.dump() << '\n';
    outputs.on_iteration(edit, line);
    progress.update(t);
    if (g_interrupted.load() && it + 1 < spec.iterations) {
      partial = true;
      break;
    }
  }
  progress.finish();
  const LossTerms final_terms = edit.evaluate();
  const int flips = edit.flipped_faces();
  json summary = log_line(final_terms);
  summary.erase("ms");
  summary.erase("stages");
  summary["final"] = true;
  summary["partial"] = partial;
  summary["iterations_done"] = edit.iteration();
  summary["flipped_faces"] = flips;
  summary["roi_faces"] = edit.roi().F.rows();
  log << summary.dump() << '\n';
  log.flush();
  DRAGD3D_CHECK_AS(IoError, log.good(), "{}: write failed (disk full?)", log_path.string());
  log.close();

  Mesh out_mesh = mesh;
  out_mesh.V = edit.vertices();
  write_mesh(out_mesh, spec.output / mesh.source_path.filename());
  write_text_atomic(spec.output / "spec.resolved.json", resolved_json.dump(1) + "\n");
  outputs.finish(edit, out_mesh, summary, resolved_json, partial);
  commit_temporary(log_tmp, log_path);
  cleanup.armed = false;

  if (!quiet)
    std::printf("%s after %lld iterations (%.1f s): max handle error %.4g (%.3g%% of the bounding-box diagonal), "
                "%d flipped face(s)\nwrote %s\n",
                partial ? "interrupted" : "done", static_cast<long long>(edit.iteration()), progress.seconds(),
                final_terms.max_handle_error, final_terms.max_handle_error_pct, flips, spec.output.string().c_str());
  return partial ? 130 : 0;
}

const Registrar registrar(10, [](CLI::App& parent) {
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
  args->o_negative = sub->add_option("--negative", args->negative, "Negative prompt (default: the spec's, else \"\")");
  args->o_views = sub->add_option("--views", args->views, "Random cameras per iteration (default: the spec's, else 4)");
  args->o_res = sub->add_option("--res", args->res,
                                "Training render size, a multiple of 8 (default: the spec's, else 512)");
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
  sub->add_flag("-q,--quiet", args->quiet, "No progress output (errors only)");
  args->o_preview_every = sub->add_option("--preview-every", args->preview_every,
                                          "Write previews/iter_N.png and preview.png every N iterations, 0: none "
                                          "(default: the spec's, else 100)");
  args->o_frame_every = sub->add_option("--frame-every", args->frame_every,
                                        "Write frames/frame_N.png every N iterations and edit.mp4 at the end when "
                                        "ffmpeg is on PATH, 0: none (default: the spec's, else 0)");
  sub->add_flag("!--no-renders", args->renders,
                "Write no images: no previews, frames, video, before.png / after.png / before_after.png "
                "(default: written)");
  sub->add_flag("!--no-report", args->report, "Do not write report.html (default: written)");
  return std::pair<CLI::App*, Action>{sub, [args] { return run_edit(*args); }};
});

}  // namespace
}  // namespace dragd3d::app
