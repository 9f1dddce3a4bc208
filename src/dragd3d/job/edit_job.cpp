#include "dragd3d/job/edit_job.h"

#include <ATen/Parallel.h>
#include <c10/util/Exception.h>

#include <chrono>
#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

#include "dragd3d/core/atomic_file.h"
#include "dragd3d/core/check.h"
#include "dragd3d/core/error.h"
#include "dragd3d/core/interrupt.h"
#include "dragd3d/core/log.h"
#include "dragd3d/deform/diffusion_prior.h"
#include "dragd3d/diffusion/model_dir.h"
#include "dragd3d/diffusion/model_source.h"
#include "dragd3d/diffusion/perp_neg.h"
#include "dragd3d/diffusion/prior_cost.h"
#include "dragd3d/job/edit_outputs.h"
#include "dragd3d/job/edit_warnings.h"
#include "dragd3d/mesh/mesh_io.h"
#include "dragd3d/mesh/normals.h"
#include "dragd3d/mesh/topology.h"
#include "dragd3d/mesh/validate.h"
#include "dragd3d/mesh/weld.h"
#include "dragd3d/render/render_backend.h"

namespace dragd3d {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// Set while the final losses of a stopped run are evaluated: the prior's term is left out (0), since
// evaluating it costs one more iteration's network passes (tens of seconds at 512² on a CPU) after
// the user asked to stop.
thread_local bool t_final_without_prior = false;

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

bool is_out_of_memory(const std::string& what) {
  for (const char* m : {"out of memory", "not enough memory", "can't allocate memory", "Cannot allocate memory"})
    if (what.find(m) != std::string::npos) return true;
  return false;
}

// A relative "output" among the overrides is relative to where the overrides came from.
void apply_override_paths(EditSpec& spec, const json& overrides, const fs::path& overrides_base) {
  if (!overrides.is_object() || !overrides.contains("output") || !overrides["output"].is_string()) return;
  const fs::path o = overrides["output"].get<std::string>();
  spec.output = (o.is_absolute() || overrides_base.empty() ? o : overrides_base / o).lexically_normal();
}

EditSpec parse_merged(const json& spec, const fs::path& base_dir, const std::string& name, const json& overrides,
                      const fs::path& overrides_base) {
  DRAGD3D_CHECK(overrides.is_object(), "{}: the overrides must be a JSON object, got {}", name, overrides.type_name());
  EditSpec s = parse_edit_spec_text(merge_overrides(spec, overrides).dump(), base_dir, name);
  apply_override_paths(s, overrides, overrides_base);
  validate_edit_spec(s);
  return s;
}

// The prior's settings from the specification (model resolved on disk, never downloaded).
// Issue 38 row 2: on the CPU, one line says what an iteration will cost (diffusion/prior_cost.h),
// from the model's configs and size before its weights load, and a run whose memory does not fit
// is refused before anything is loaded or written.
void estimate_cpu_prior_cost(const EditSpec& spec, const DiffusionPriorSettings& ps, const EditJobOptions& options) {
  UNet2DConditionConfig unet;
  AutoencoderKLConfig vae;
  PriorCostInputs in;
  // A folder or file that is not a model gets its own error from the loader, which says what is
  // missing; the estimate is then skipped.
  std::error_code ec;
  if (fs::is_directory(ps.model_dir, ec) &&
      !(fs::is_regular_file(ps.model_dir / "unet" / "config.json", ec) &&
        fs::is_regular_file(ps.model_dir / "vae" / "config.json", ec)))
    return;
  const ModelSource source = ModelSource::open(ps.model_dir.string());
  if (const SingleFileCheckpoint* single = source.single_file()) {
    unet = single->info().unet;
    vae = single->info().vae;
    for (const char* net : {"unet", "vae"})
      if (const auto it = single->info().parameters.find(net); it != single->info().parameters.end())
        in.weight_bytes += 4.0 * static_cast<double>(it->second);
  } else {
    unet = UNet2DConditionConfig::from_json_file(ps.model_dir / "unet" / "config.json");
    vae = AutoencoderKLConfig::from_json_file(ps.model_dir / "vae" / "config.json");
    for (const char* net : {"unet", "vae"}) {
      const auto size = fs::file_size(ps.model_dir / net / "diffusion_pytorch_model.safetensors", ec);
      if (!ec) in.weight_bytes += static_cast<double>(size);  // float32 files; half files load as float32 too
    }
  }
  in.resolution = spec.resolution;
  in.views = spec.views;
  in.dds = ps.guidance.mode == ScoreDistillation::DDS;
  in.perp_neg_slots = kPerpNegSlots;
  in.vae_checkpointing = spec.vae_checkpointing;
  in.threads = at::get_num_threads();
  const PriorCostEstimate e = estimate_prior_cost(unet, vae, in);
  if (options.info) options.info(prior_cost_line(e, in));
  try {
    check_prior_memory(e, in, available_memory_bytes());
  } catch (const InvalidInput& err) {
    throw InvalidInput(fmt::format("{}: {}", spec.name, err.what()));
  }
}

std::unique_ptr<DiffusionPrior> make_prior(const EditSpec& spec, const Mesh& mesh, const Normalisation& n,
                                           const EditJobOptions& options) {
  DiffusionPriorSettings ps;
  try {
    ps.model_dir = resolve_model_dir(spec.model);
  } catch (const ModelLoadError& e) {
    throw ModelLoadError(fmt::format("{}: {}", spec.name, e.what()));
  }
  ps.model_options.model_config = spec.model_config;
  ps.model_options.tokenizer = spec.tokenizer;
  ps.model_options.prediction = spec.prediction;
  ps.prompt = spec.prompt;
  ps.negative_prompt = spec.negative_prompt;
  ps.guidance.mode = parse_score_distillation(spec.prior);
  ps.guidance.guidance_scale = spec.guidance_scale;
  ps.guidance.grad_scale = spec.grad_scale;
  ps.guidance.t_min = spec.t_min;
  ps.guidance.t_max = spec.t_max;
  ps.weight = spec.weight_prior;
  ps.views = spec.views;
  ps.fixed_views = spec.fixed_views;
  ps.texture = spec.texture;
  ps.resolution = spec.resolution;
  ps.front_azimuth_deg = spec.front_azimuth_deg;
  ps.device = spec.device;
  ps.dtype = spec.dtype;
  ps.vae_checkpointing = spec.vae_checkpointing;
  ps.render.backend = parse_render_backend(spec.render_backend);
  ps.render.rasterizer = parse_rasterizer(spec.rasterizer);
  ps.seed = spec.seed;
  try {  // dtype against device etc., before the (slow) load; the message names the spec
    DiffusionPrior::check_settings(ps);
  } catch (const InvalidInput& e) {
    throw InvalidInput(fmt::format("{}: {}", spec.name, e.what()));
  }
  if (ps.device == "cpu") estimate_cpu_prior_cost(spec, ps, options);
  if (options.info) {
    const std::string where = ps.model_dir.string() == spec.model ? "" : " from " + ps.model_dir.string();
    options.info(fmt::format("loading {}{} ({}, {})", spec.model, where, spec.device, spec.dtype));
  }
  return std::make_unique<DiffusionPrior>(mesh, n, ps);
}

// log.jsonl's final line: the losses at the final parameters (`final_terms`) and the run's counts.
json summary_line(const Edit& edit, const LossTerms& final_terms, int flipped_faces, bool partial) {
  json summary = edit_log_line(final_terms);
  summary.erase("ms");
  summary.erase("threads");
  summary.erase("stages");
  summary["final"] = true;
  summary["partial"] = partial;
  summary["iterations_done"] = edit.iteration();
  summary["flipped_faces"] = flipped_faces;
  summary["roi_faces"] = edit.roi().F.rows();
  return summary;
}

}  // namespace

json merge_overrides(json target, const json& patch) {
  if (!patch.is_object()) return patch;
  if (!target.is_object()) target = json::object();
  for (auto it = patch.begin(); it != patch.end(); ++it) {
    if (it.value().is_null())
      target.erase(it.key());
    else
      target[it.key()] = merge_overrides(target.contains(it.key()) ? target[it.key()] : json(), it.value());
  }
  return target;
}

EditSpec load_edit_spec(const fs::path& path, const json& overrides, const fs::path& overrides_base) {
  // The file alone first, so its own errors read exactly as without overrides.
  EditSpec s = parse_edit_spec(path);
  if (overrides.is_object() && overrides.empty()) return s;
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  fs::path base = path.parent_path();
  if (base.empty()) base = ".";
  // The file parsed, so it is JSON with finite numbers.
  s = parse_merged(json::parse(ss.str()), fs::absolute(base), path.filename().string(), overrides, overrides_base);
  s.spec_path = path;
  return s;
}

EditSpec load_edit_spec_json(const json& spec, const fs::path& base_dir, const std::string& name,
                             const json& overrides, const fs::path& overrides_base) {
  return parse_merged(spec, base_dir, name, overrides, overrides_base);
}

json edit_log_line(const LossTerms& t, const DiffusionPrior* prior) {
  json line{{"iteration", t.iteration},
            {"loss", t.total},
            {"user", t.user},
            {"reg", t.reg},
            {"boundary", t.boundary},
            {"prior", t.prior},
            {"fold", t.fold},
            {"fold_active_faces", t.fold_active_faces},
            {"fold_active_creases", t.fold_active_creases},
            {"refused_halvings", t.refused_halvings},
            {"max_handle_error", t.max_handle_error},
            {"max_handle_error_pct", t.max_handle_error_pct},
            {"lr", t.learning_rate},
            {"ms", t.milliseconds},
            {"threads", t.threads}};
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

EditJob::EditJob(EditSpec spec, EditJobOptions options)
    : spec_(std::move(spec)), options_(std::move(options)) {
  validate_edit_spec(spec_);
  if (options_.write_outputs) check_output_folder(spec_.output);
  mesh_ = read_mesh(spec_.mesh, options_.reference_check);
  // Before any work: where the result goes, and what the mesh must be (finite; welded if it is
  // a triangle soup; no duplicate faces).
  const std::string file = spec_.mesh.string();
  if (options_.write_outputs) check_mesh_writable(mesh_, spec_.output / mesh_.source_path.filename());
  check_finite_coordinates(mesh_, file);
  std::optional<double> weld_applied;
  if (spec_.weld == "on" || (spec_.weld == "auto" && is_triangle_soup(mesh_.F))) {
    const double diagonal = bounding_box_diagonal(mesh_.V);
    int components_before = 0, components_after = 0;
    connected_components(mesh_.F, &components_before);
    WeldResult w = weld_vertices(mesh_.V, mesh_.F, spec_.weld_tolerance * diagonal);
    if (w.merged > 0) {
      for (Eigen::Index f = 0; f < w.F.rows(); ++f)
        DRAGD3D_CHECK(w.F(f, 0) != w.F(f, 1) && w.F(f, 1) != w.F(f, 2) && w.F(f, 0) != w.F(f, 2),
                      "{}: welding within {} of the bounding-box diagonal collapses face {} (vertices {} {} {}); give a "
                      "smaller tolerance (--weld EPS) or --no-weld",
                      file, spec_.weld_tolerance, f, mesh_.F(f, 0), mesh_.F(f, 1), mesh_.F(f, 2));
      connected_components(w.F, &components_after);
      const std::string what = fmt::format(
          "{}: welded {} coincident vertices (within {} of the bounding-box diagonal): {} connected components "
          "become {}; the result keeps the file's vertices and faces, each welded vertex moving with the one it "
          "joins",
          file, w.merged, spec_.weld_tolerance, components_before, components_after);
      if (spec_.weld == "auto")
        log::warn("{} (a triangle soup: most faces share no edge; weld: false / --no-weld edits it as it is)", what);
      else
        log::info("{}", what);
      input_ = mesh_;
      mesh_.F = std::move(w.F);
      representative_ = std::move(w.representative);
      welded_ = true;
    }
    weld_applied = spec_.weld_tolerance;
  }
  for (const std::string& w : check_mesh_editable(mesh_, file)) log::warn("{}", w);
  resolved_ = resolve_edit_spec(spec_, input_mesh());
  resolved_json_ = resolved_spec_json(spec_, resolved_);
  // The weld as applied, so that a rerun from spec.resolved.json welds (or not) alike.
  resolved_json_["weld"] = weld_applied ? json(*weld_applied) : json(false);
  EditSettings settings = resolved_.settings;
  if (spec_.prior != "none") {
    prior_ = make_prior(spec_, mesh_, settings.normalisation, options_);
    settings.prior = [term = prior_->term()](const PriorInput& in) {
      return t_final_without_prior ? in.roi_vertices.mul(0).sum() : term(in);
    };
  }
  edit_ = std::make_unique<Edit>(mesh_.V, mesh_.F, settings);
  for (const std::string& w : edit_warnings(mesh_, input_mesh(), spec_, resolved_, *edit_)) log::warn("{}", w);
}

Eigen::MatrixXd EditJob::output_vertices(const Eigen::MatrixXd& V) const {
  if (!welded_) return V;
  // A vertex welded onto an exact copy takes its position (the copies stay bit-for-bit coincident);
  // one welded within the tolerance takes its displacement, so a vertex outside the region keeps
  // its own position exactly.
  Eigen::MatrixXd out = V;
  const Eigen::MatrixXd& rest = mesh_.V;
  for (Eigen::Index i = 0; i < out.rows(); ++i) {
    const int r = representative_[i];
    if (r == i) continue;
    out.row(i) = rest.row(i) == rest.row(r) ? V.row(r) : Eigen::RowVector3d(rest.row(i) + (V.row(r) - rest.row(r)));
  }
  return out;
}

Mesh EditJob::output_mesh(const Eigen::MatrixXd& V) const { return with_positions(input_mesh(), output_vertices(V)); }

EditJob::~EditJob() = default;

EditJobResult EditJob::run(const EditJobHooks& hooks) {
  DRAGD3D_CHECK(!ran_, "EditJob::run: a job runs once");
  ran_ = true;
  Edit& edit = *edit_;
  const bool write = options_.write_outputs;
  Cleanup cleanup;
  std::ofstream log;
  fs::path log_path, log_tmp;
  std::unique_ptr<EditOutputs> outputs;
  if (write) {
    cleanup.created_dirs = create_folders(spec_.output);
    cleanup.snapshot(spec_.output);
    log_path = spec_.output / "log.jsonl";
    log_tmp = temporary_path_for(log_path);
    log.open(log_tmp, std::ios::binary);
    DRAGD3D_CHECK_AS(IoError, log.good(), "{}: cannot write", log_path.string());
    EditOutputOptions output_options;
    output_options.preview_every = spec_.preview_every;
    output_options.frame_every = spec_.frame_every;
    output_options.renders = options_.renders;
    output_options.report = options_.report;
    output_options.quiet = options_.quiet;
    outputs = std::make_unique<EditOutputs>(spec_.output, mesh_, spec_, resolved_, edit, output_options);
  }

  const auto start = std::chrono::steady_clock::now();
  EditJobResult result;
  for (int64_t it = edit.iteration(); it < spec_.iterations; ++it) {
    json line;
    LossTerms t;
    try {
      // Ctrl-C inside the iteration (between network blocks and render passes) ends it here; the
      // mesh is the last complete iteration's (Edit::step changes nothing before its backward).
      InterruptibleScope interruptible;
      t = step(hooks, line);
    } catch (const Interrupted&) {
      result.partial = true;
      break;
    }
    if (write) {
      log << line.dump() << '\n';
      outputs->on_iteration(edit, line);
    }
    if (hooks.on_iteration) hooks.on_iteration(edit, t, line);
    if (hooks.cancelled && hooks.cancelled() && it + 1 < spec_.iterations) {
      result.partial = true;
      break;
    }
  }
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  {
    t_final_without_prior = result.partial;
    struct Reset {
      ~Reset() { t_final_without_prior = false; }
    } reset;
    result.final_terms = edit.evaluate();
  }
  result.flipped_faces = edit.flipped_faces();
  result.iterations_done = edit.iteration();
  const json summary = summary_line(edit, result.final_terms, result.flipped_faces, result.partial);
  result.summary = summary;
  result.vertices = output_vertices(edit.vertices());
  if (!write) return result;

  log << summary.dump() << '\n';
  log.flush();
  DRAGD3D_CHECK_AS(IoError, log.good(), "{}: write failed (disk full?)", log_path.string());
  log.close();
  const Mesh out_mesh = with_positions(input_mesh(), result.vertices);  // normals recomputed
  write_mesh(out_mesh, spec_.output / mesh_.source_path.filename());
  write_text_atomic(spec_.output / "spec.resolved.json", resolved_json_.dump(1) + "\n");
  outputs->finish(edit, out_mesh, summary, resolved_json_, result.partial);
  commit_temporary(log_tmp, log_path);
  cleanup.armed = false;
  return result;
}

LossTerms EditJob::step(const EditJobHooks& hooks, json& log_line) {
  Edit& edit = *edit_;
  const int64_t it = edit.iteration();
  for (const TargetChange& change : spec_.target_schedule)  // strictly increasing iterations
    if (change.iteration == it) edit.set_targets(change.targets);
  if (hooks.new_targets)
    if (std::optional<std::vector<Eigen::Vector3d>> targets = hooks.new_targets()) edit.set_targets(*targets);
  LossTerms t;
  try {
    t = edit.step();
  } catch (const c10::Error& e) {
    // A check point's Interrupted thrown in autograd's backward may come back wrapped.
    if (interrupt_requested()) throw Interrupted(interrupt_signal());
    const std::string what = e.what_without_backtrace();
    if (is_out_of_memory(what))
      throw Error(fmt::format(
          "iteration {}: out of memory on {} ({} views at {}²); try --vae-checkpointing, fewer --views, a smaller "
          "--res, or --dtype float16 / bfloat16 on CUDA",
          it, spec_.device, spec_.views, spec_.resolution));
    throw Error(fmt::format("iteration {}: {}", it, what.substr(0, what.find('\n'))));
  }
  DRAGD3D_CHECK_AS(SolverError, std::isfinite(t.total),
                   "iteration {}: the loss is not finite (try a smaller learning_rate)", it);
  log_line = edit_log_line(t, prior_.get());
  return t;
}

json EditJob::summary(bool partial) {
  return summary_line(*edit_, edit_->evaluate(), edit_->flipped_faces(), partial);
}

}  // namespace dragd3d
