#include "dragd3d/serve/jobs.h"

#include <ATen/ATen.h>
#include <c10/core/GradMode.h>

#include <algorithm>

#include "dragd3d/core/check.h"
#include "dragd3d/core/error.h"
#include "dragd3d/core/log.h"
#include "dragd3d/core/threads.h"
#include "dragd3d/diffusion/attention_backend.h"
#include "dragd3d/job/arap_job.h"
#include "dragd3d/job/edit_job.h"
#include "dragd3d/mesh/mesh_io.h"
#include "dragd3d/render/contact_sheet.h"
#include "dragd3d/render/image_io.h"
#include "dragd3d/render/renderer.h"
#include "dragd3d/serve/file_access.h"
#include "dragd3d/serve/job_warnings.h"

namespace dragd3d::serve {

namespace fs = std::filesystem;
using nlohmann::json;
using Clock = std::chrono::steady_clock;

namespace {

constexpr auto kFrameInterval = std::chrono::milliseconds(33);  // ≤ 30 frames a second
constexpr int kPreviewResolution = 160;

// The prior's preview: the canonical views of the current pose.
std::string preview_png(const RenderMesh& rest, const std::vector<Camera>& cams, Edit& edit, const Normalisation& n) {
  c10::AutoGradMode no_grad(false);
  const Eigen::MatrixXd V = edit.vertices();
  const Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor> Vn = apply_normalisation(V, n);
  const at::Tensor P = at::from_blob(const_cast<double*>(Vn.data()), {Vn.rows(), 3}, at::kDouble).to(at::kFloat);
  return encode_png(contact_sheet(render_images(rest.with_positions(P), cams, preview_options()), 4));
}

}  // namespace

ServerJob::ServerJob(std::string id, std::string method, EditSpec spec, fs::path mesh_path,
                     std::shared_ptr<ServerJob> resume_from, std::chrono::seconds orphan_timeout, ReferenceCheck check)
    : id_(std::move(id)), method_(std::move(method)), spec_(std::move(spec)), mesh_path_(std::move(mesh_path)),
      orphan_timeout_(orphan_timeout), check_(std::move(check)) {
  state_.status = "loading";
  worker_ = std::thread([this, resume_from] { work(resume_from); });
}

ServerJob::~ServerJob() {
  cancel();
  join();
}

void ServerJob::join() {
  if (worker_.joinable() && worker_.get_id() != std::this_thread::get_id()) worker_.join();
}

JobSnapshot ServerJob::snapshot() const {
  std::lock_guard<std::mutex> lock(m_);
  return state_;
}

JobSnapshot ServerJob::wait(uint64_t seen_line, uint64_t seen_frame, uint64_t seen_preview,
                            std::chrono::milliseconds timeout) const {
  std::unique_lock<std::mutex> lock(m_);
  cv_.wait_for(lock, timeout, [&] {
    return state_.line_seq != seen_line || state_.frame_seq != seen_frame || state_.preview_seq != seen_preview ||
           state_.finished();
  });
  return state_;
}

bool ServerJob::wait_started(std::chrono::milliseconds timeout) const {
  std::unique_lock<std::mutex> lock(m_);
  return cv_.wait_for(lock, timeout, [&] { return started_ || state_.finished(); });
}

std::vector<int> ServerJob::roi_vertices() const {
  std::lock_guard<std::mutex> lock(m_);
  return roi_vertices_;
}

int ServerJob::handle_count() const { return static_cast<int>(spec_.handles.size()); }

void ServerJob::set_targets(const std::vector<Eigen::Vector3d>& targets) {
  DRAGD3D_CHECK(targets.size() == spec_.handles.size(), "targets: {} given for {} handle(s)", targets.size(),
                spec_.handles.size());
  for (size_t k = 0; k < targets.size(); ++k)
    DRAGD3D_CHECK(targets[k].allFinite(), "targets[{}] is not finite", k);
  std::lock_guard<std::mutex> lock(m_);
  DRAGD3D_CHECK(!state_.finished(), "job {} has finished ({}): start a new one", id_, state_.status);
  DRAGD3D_CHECK(method_ == "edit", "job {} is an ARAP run: its targets are fixed", id_);
  pending_targets_ = targets;
  targets_ = targets;
}

std::vector<Eigen::Vector3d> ServerJob::targets() const {
  std::lock_guard<std::mutex> lock(m_);
  return targets_;
}

json ServerJob::history() const {
  std::lock_guard<std::mutex> lock(m_);
  json out = json::array();
  for (const auto& p : history_) out.push_back({static_cast<int64_t>(p[0]), p[1], p[2]});
  return out;
}

std::vector<TargetChange> ServerJob::target_schedule() const {
  std::lock_guard<std::mutex> lock(m_);
  return schedule_;
}

void ServerJob::stream_opened() {
  std::lock_guard<std::mutex> lock(m_);
  ++streams_;
}

void ServerJob::stream_closed() {
  std::lock_guard<std::mutex> lock(m_);
  --streams_;
  last_stream_ = Clock::now();
}

bool ServerJob::orphaned() const {
  std::lock_guard<std::mutex> lock(m_);
  return streams_ <= 0 && Clock::now() - last_stream_ > orphan_timeout_;
}

Eigen::MatrixXd ServerJob::vertices() const {
  std::lock_guard<std::mutex> lock(m_);
  return vertices_;
}

const Mesh& ServerJob::mesh() const { return mesh_; }

json ServerJob::resolved_spec() const {
  std::lock_guard<std::mutex> lock(m_);
  return resolved_spec_;
}

void ServerJob::publish_frame(const Eigen::MatrixXd& roi_positions, int64_t iteration) {
  std::vector<float> p(static_cast<size_t>(roi_positions.size()));
  for (Eigen::Index i = 0, k = 0; i < roi_positions.rows(); ++i)
    for (int c = 0; c < 3; ++c) p[static_cast<size_t>(k++)] = static_cast<float>(roi_positions(i, c));
  {
    std::lock_guard<std::mutex> lock(m_);
    for (size_t i = 0; i < roi_vertices_.size(); ++i) vertices_.row(roi_vertices_[i]) = roi_positions.row(i);
    state_.roi_positions = std::move(p);
    state_.frame_iteration = iteration;
    ++state_.frame_seq;
    target_changed_ = false;
    last_frame_ = Clock::now();
  }
  cv_.notify_all();
}

void ServerJob::work(std::shared_ptr<ServerJob> resume_from) {
  // Last of all, the memory the job freed goes back to the OS (the allocator keeps it meanwhile),
  // with the transformed convolution weights of the models it loaded.
  struct Release {
    ~Release() {
      release_unused_winograd_weights();
      release_free_memory();
    }
  } const release;
  // The library's warnings (a region split in components, a render that failed) go to the
  // page too, through the job's status and events.
  const WarningCapture capture([this](const std::string& w) {
    {
      std::lock_guard<std::mutex> lock(m_);
      if (state_.warnings.size() < 50) state_.warnings.push_back(w);
    }
    cv_.notify_all();
  });
  auto fail = [&](const std::string& message) {
    {
      std::lock_guard<std::mutex> lock(m_);
      state_.status = "failed";
      state_.error = message;
    }
    cv_.notify_all();
  };
  try {
    if (method_ == "arap") {
      Mesh mesh = read_mesh(spec_.mesh, check_);
      const ResolvedEdit resolved = resolve_edit_spec(spec_, mesh);
      {
        std::lock_guard<std::mutex> lock(m_);
        mesh_ = mesh;
        vertices_ = mesh.V;
        roi_vertices_.resize(static_cast<size_t>(mesh.num_vertices()));
        for (int v = 0; v < mesh.num_vertices(); ++v) roi_vertices_[static_cast<size_t>(v)] = v;
        for (const SurfaceHandle& h : resolved.settings.handles) targets_.push_back(h.target);
        resolved_spec_ = resolved_spec_json(spec_, resolved);
        state_.status = "running";
        started_ = true;
      }
      cv_.notify_all();
      const ArapJobResult r = run_arap_job(mesh, resolved, spec_.name);
      publish_frame(r.vertices, 0);
      std::lock_guard<std::mutex> lock(m_);
      vertices_ = r.vertices;
      state_.summary = r.summary;
      state_.last_line = r.summary;
      ++state_.line_seq;
      state_.status = "done";
    } else {
      EditJobOptions options;
      options.write_outputs = false;
      options.quiet = true;
      options.reference_check = check_;
      auto job = std::make_unique<EditJob>(spec_, options);
      Edit& edit = job->edit();
      std::string resumed;
      if (resume_from) {
        resume_from->join();
        const EditJob* old = resume_from->edit_job();
        if (old && old->edit().roi().face_to_full.size() == edit.roi().face_to_full.size() &&
            old->edit().roi().face_to_full == edit.roi().face_to_full) {
          edit.restore_parameters(old->edit().parameters());
          resumed = resume_from->id();
        }
      }
      const Normalisation n = job->resolved().settings.normalisation;
      RenderMesh preview_mesh;
      std::vector<Camera> preview_cams;
      const bool previews = spec_.prior != "none" && spec_.preview_every > 0;
      if (previews) {
        preview_mesh = make_render_mesh(job->mesh(), n);
        preview_cams = frame_views(canonical_views("front,side,back,top", kPreviewResolution),
                                   {apply_normalisation(job->mesh().V, n)}, 0.85);
      }
      {
        std::lock_guard<std::mutex> lock(m_);
        mesh_ = job->mesh();
        vertices_ = edit.vertices();
        const SubMesh& roi = edit.roi();
        roi_vertices_.assign(roi.vertex_to_full.data(), roi.vertex_to_full.data() + roi.vertex_to_full.size());
        for (const SurfaceHandle& h : job->resolved().settings.handles) targets_.push_back(h.target);
        resolved_spec_ = job->resolved_json();
        state_.resumed_from = resumed;
        state_.status = "running";
        started_ = true;
        job_ = std::move(job);
      }
      cv_.notify_all();
      if (!resumed.empty()) log::info("job {}: resumed from job {}'s parameters", id_, resumed);

      auto roi_positions = [&]() {
        const at::Tensor Vn = edit.roi_vertices_normalised().contiguous();
        Eigen::MatrixXd P(Vn.size(0), 3);
        const double* d = Vn.data_ptr<double>();
        for (Eigen::Index i = 0; i < P.rows(); ++i)
          for (int c = 0; c < 3; ++c) P(i, c) = d[3 * i + c] / n.scale + n.center[c];
        return P;
      };
      EditJobHooks hooks;
      hooks.new_targets = [&]() -> std::optional<std::vector<Eigen::Vector3d>> {
        std::lock_guard<std::mutex> lock(m_);
        if (!pending_targets_) return std::nullopt;
        std::vector<Eigen::Vector3d> t = std::move(*pending_targets_);
        pending_targets_.reset();
        const int64_t it = edit.iteration();
        if (!schedule_.empty() && schedule_.back().iteration == it)
          schedule_.back().targets = t;
        else
          schedule_.push_back({it, t});
        target_changed_ = true;
        return t;
      };
      hooks.on_iteration = [&](Edit& e, const LossTerms& t, const json& line) {
        bool frame = false;
        {
          std::lock_guard<std::mutex> lock(m_);
          state_.last_line = line;
          state_.iteration = e.iteration();
          if (t.iteration % history_stride_ == 0) {
            history_.push_back({static_cast<double>(t.iteration), t.total, t.max_handle_error_pct});
            if (history_.size() > kHistoryPoints) {  // keep every other point, and take every other from now
              size_t k = 0;
              for (size_t i = 0; i < history_.size(); i += 2) history_[k++] = history_[i];
              history_.resize(k);
              history_stride_ *= 2;
            }
          }
          ++state_.line_seq;
          frame = target_changed_ || Clock::now() - last_frame_ >= kFrameInterval;
        }
        cv_.notify_all();
        if (frame) publish_frame(roi_positions(), e.iteration());
        if (previews && e.iteration() % spec_.preview_every == 0) {
          std::string png = preview_png(preview_mesh, preview_cams, e, n);
          {
            std::lock_guard<std::mutex> lock(m_);
            state_.preview_png = std::move(png);
            state_.preview_iteration = e.iteration();
            ++state_.preview_seq;
          }
          cv_.notify_all();
        }
      };
      hooks.cancelled = [&] { return cancel_.load() || orphaned(); };
      const EditJobResult r = job_->run(hooks);
      publish_frame(roi_positions(), r.iterations_done);
      std::lock_guard<std::mutex> lock(m_);
      vertices_ = r.vertices;
      state_.summary = r.summary;
      state_.iteration = r.iterations_done;
      state_.status = r.partial ? "stopped" : "done";
    }
  } catch (const OutsideRoot& e) {
    {
      std::lock_guard<std::mutex> lock(m_);
      state_.outside_root = true;
    }
    fail(e.what());
    return;
  } catch (const std::exception& e) {
    fail(e.what());
    return;
  }
  cv_.notify_all();
}

JobRegistry::~JobRegistry() {
  std::vector<std::shared_ptr<ServerJob>> jobs = all();
  for (auto& j : jobs) j->cancel();
  for (auto& j : jobs) j->join();
}

std::shared_ptr<ServerJob> JobRegistry::start(const std::string& method, EditSpec spec, const fs::path& mesh_path,
                                              const std::string& resume) {
  std::lock_guard<std::mutex> lock(m_);
  std::shared_ptr<ServerJob> from;
  if (!resume.empty()) {
    const auto it = jobs_.find(resume);
    DRAGD3D_CHECK(it != jobs_.end(), "resume = \"{}\": no such job", resume);
    from = it->second;
    from->cancel();  // a resumed job takes over from the old one
  }
  for (const auto& [id, job] : jobs_)
    if (job != from && job->mesh_path() == mesh_path && !job->snapshot().finished())
      throw Conflict(fmt::format("job {} is still running on {}: stop it first (POST /api/jobs/{}/cancel)", id,
                                 mesh_path.filename().string(), id));
  const std::string id = std::to_string(next_++);
  auto job = std::make_shared<ServerJob>(id, method, std::move(spec), mesh_path, from, orphan_timeout_, check_);
  jobs_[id] = job;
  order_.push_back(id);
  // Keep the 16 latest jobs (the finished ones among the older are dropped).
  while (order_.size() > 16) {
    const auto old = jobs_.find(order_.front());
    if (old != jobs_.end() && !old->second->snapshot().finished()) break;
    if (old != jobs_.end()) jobs_.erase(old);
    order_.erase(order_.begin());
  }
  return job;
}

std::shared_ptr<ServerJob> JobRegistry::find(const std::string& id) const {
  std::lock_guard<std::mutex> lock(m_);
  const auto it = jobs_.find(id);
  return it == jobs_.end() ? nullptr : it->second;
}

std::vector<std::shared_ptr<ServerJob>> JobRegistry::all() const {
  std::lock_guard<std::mutex> lock(m_);
  std::vector<std::shared_ptr<ServerJob>> out;
  for (const std::string& id : order_)
    if (const auto it = jobs_.find(id); it != jobs_.end()) out.push_back(it->second);
  return out;
}

}  // namespace dragd3d::serve
