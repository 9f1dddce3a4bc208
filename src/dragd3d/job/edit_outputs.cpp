#include "dragd3d/job/edit_outputs.h"

#include <ATen/ATen.h>
#include <c10/core/GradMode.h>
#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <fstream>

#include "dragd3d/core/atomic_file.h"
#include "dragd3d/core/check.h"
#include "dragd3d/core/error.h"
#include "dragd3d/core/log.h"
#include "dragd3d/render/contact_sheet.h"
#include "dragd3d/render/overlay.h"
#include "dragd3d/render/renderer.h"
#include "dragd3d/job/report.h"

extern char** environ;

namespace dragd3d {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr const char* kViews = "front,side,back,top";
constexpr const char* kFramePattern = "frame_%06d.png";
constexpr double kPreviewFill = 0.85;  // previews are framed by the input, with room for the motion

at::Tensor positions_tensor(const Eigen::MatrixXd& V, const Normalisation& n) {
  const Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor> Vn = apply_normalisation(V, n);
  return at::from_blob(const_cast<double*>(Vn.data()), {Vn.rows(), 3}, at::kDouble).to(at::kFloat);
}

// Handles red, targets blue, a line between them; sizes scale with the view's resolution. A
// marker the mesh hides in this view (`rast`: its rasterisation) is drawn faded, not over it.
void draw_markers(Image& img, const at::Tensor& rast, int view, const Camera& cam,
                  const std::vector<Eigen::Vector3d>& handles, const std::vector<Eigen::Vector3d>& targets) {
  const double s = cam.width / 512.0;
  const std::vector<char> handle_seen = points_visible(rast, view, cam, handles),
                          target_seen = points_visible(rast, view, cam, targets);
  auto opacity = [](char seen) { return seen ? 1.0 : kHiddenMarkerOpacity; };
  for (size_t h = 0; h < handles.size() && h < targets.size(); ++h) {
    const Eigen::Vector2d p = project_to_pixel(cam, handles[h]), q = project_to_pixel(cam, targets[h]);
    if (handle_seen[h] || target_seen[h]) draw_line(img, p.x(), p.y(), q.x(), q.y(), Rgb{70, 70, 200}, std::max(1.0, 2.0 * s));
  }
  for (size_t t = 0; t < targets.size(); ++t) {
    const Eigen::Vector2d q = project_to_pixel(cam, targets[t]);
    draw_disc(img, q.x(), q.y(), std::max(2.5, 5.0 * s), kTargetColor, true, opacity(target_seen[t]));
  }
  for (size_t h = 0; h < handles.size(); ++h) {
    const Eigen::Vector2d p = project_to_pixel(cam, handles[h]);
    draw_disc(img, p.x(), p.y(), std::max(2.5, 5.0 * s), kHandleColor, true, opacity(handle_seen[h]));
  }
}

std::string find_on_path(const std::string& program) {
  const char* path = std::getenv("PATH");
  if (!path) return {};
  std::string dirs = path;
  size_t start = 0;
  while (start <= dirs.size()) {
    const size_t end = std::min(dirs.find(':', start), dirs.size());
    const fs::path dir = end > start ? fs::path(dirs.substr(start, end - start)) : fs::path(".");
    const fs::path candidate = dir / program;
    std::error_code ec;
    if (fs::is_regular_file(candidate, ec) && ::access(candidate.c_str(), X_OK) == 0) return candidate.string();
    start = end + 1;
  }
  return {};
}

// Runs `argv` (no shell) with stdin from /dev/null and stdout + stderr into `log_path`; returns the
// exit status, or −1 when it could not be started or was killed.
int run_program(const std::vector<std::string>& argv, const fs::path& log_path) {
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, STDIN_FILENO, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&actions, STDOUT_FILENO, STDERR_FILENO);
  std::vector<char*> args;
  for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  pid_t pid = 0;
  const int rc = posix_spawn(&pid, argv[0].c_str(), &actions, nullptr, args.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) return -1;
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0)
    if (errno != EINTR) return -1;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

std::string last_line(const fs::path& p) {
  std::ifstream in(p);
  std::string line, last;
  while (std::getline(in, line))
    if (!line.empty()) last = line;
  return last;
}

}  // namespace

struct EditOutputs::Impl {
  Normalisation normalisation;
  RenderMesh mesh;                 // the input, normalised; previews swap in the current positions
  std::vector<Camera> cameras;     // preview / frame views
  std::vector<int> roi_faces, rigid_faces;
  std::vector<Eigen::Vector3d> targets, rest_handles;  // normalised frame
  Eigen::MatrixXd input_n;          // the input's vertices, normalised frame
  bool ok = true;                  // false after a failure: no more previews and frames

  std::vector<Eigen::Vector3d> normalised(const Eigen::MatrixXd& P) const {
    std::vector<Eigen::Vector3d> out;
    for (Eigen::Index i = 0; i < P.rows(); ++i)
      out.push_back((P.row(i).transpose() - normalisation.center) * normalisation.scale);
    return out;
  }

  // The preview views of the mesh at positions `V` (input frame) with tints and markers.
  std::vector<Image> views(const Eigen::MatrixXd& V, const std::vector<Eigen::Vector3d>& handles) const {
    c10::AutoGradMode no_grad(false);
    const RenderResult r = render_full(mesh.with_positions(positions_tensor(V, normalisation)), cameras, preview_options());
    std::vector<Image> tiles;
    for (size_t b = 0; b < cameras.size(); ++b) {
      Image img = tensor_to_image(r.image[static_cast<int64_t>(b)]);
      if (!roi_faces.empty() || !rigid_faces.empty()) {
        const std::vector<int> ids = face_id_buffer(r.rast, static_cast<int>(b));
        if (!roi_faces.empty()) tint_faces(img, ids, roi_faces, kRoiColor, 0.3);
        if (!rigid_faces.empty()) tint_faces(img, ids, rigid_faces, kRigidColor, 0.35);
      }
      draw_markers(img, r.rast, static_cast<int>(b), cameras[b], handles, targets);
      tiles.push_back(std::move(img));
    }
    return tiles;
  }
};

EditOutputs::EditOutputs(const fs::path& out_dir, const Mesh& input, const EditSpec& spec, const ResolvedEdit& resolved,
                         const Edit& edit, EditOutputOptions options)
    : out_(out_dir), options_(options), name_(spec.name), prompt_(spec.prompt), prior_(spec.prior),
      impl_(std::make_unique<Impl>()) {
  DRAGD3D_CHECK(options_.preview_every >= 0 && options_.frame_every >= 0,
                "preview_every = {} and frame_every = {} must be >= 0", options_.preview_every, options_.frame_every);
  if (!options_.renders) return;
  Impl& m = *impl_;
  try {
    m.normalisation = resolved.settings.normalisation;
    m.mesh = make_render_mesh(input, m.normalisation);
    // Framed for people by the input (the training cameras keep the paper's distance); a margin
    // for the edit's motion.
    m.input_n = apply_normalisation(input.V, m.normalisation);
    m.cameras = frame_views(canonical_views(kViews, options_.preview_resolution), {m.input_n}, kPreviewFill);
    const Eigen::VectorXi& roi = edit.roi().face_to_full;
    if (roi.size() < input.num_faces()) m.roi_faces.assign(roi.data(), roi.data() + roi.size());
    std::sort(m.roi_faces.begin(), m.roi_faces.end());
    m.rigid_faces = resolved.settings.rigid_faces;
    for (const SurfaceHandle& h : resolved.settings.handles)
      m.targets.push_back((h.target - m.normalisation.center) * m.normalisation.scale);
    for (const Eigen::Vector3d& p : resolved.handle_points)
      m.rest_handles.push_back((p - m.normalisation.center) * m.normalisation.scale);
  } catch (const std::exception& e) {
    log::warn("previews and before/after images not written: {}", e.what());
    options_.renders = false;
    return;
  }
  for (const auto& [every, sub] : {std::pair{options_.preview_every, "previews"}, {options_.frame_every, "frames"}}) {
    if (every <= 0) continue;
    const fs::path dir = out_ / sub;
    std::error_code ec;
    if (fs::is_directory(dir, ec)) continue;
    fs::create_directory(dir, ec);
    DRAGD3D_CHECK_AS(IoError, !ec, "{}: cannot create the folder ({})", dir.string(), ec.message());
    created_dirs_.push_back(dir);
  }
  if (options_.frame_every > 0) {
    // Frame 0 is the rest state (the input mesh, handles at their rest positions).
    const auto t0 = std::chrono::steady_clock::now();
    try {
      const std::vector<Image> tiles = m.views(input.V, m.rest_handles);
      const fs::path p = out_ / "frames" / fmt::format("frame_{:06d}.png", 0);
      write_png(p, contact_sheet(tiles, 2));
      frames_.push_back(p);
      last_frame_ = 0;
      image_ms_ += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      ++images_timed_;
    } catch (const std::exception& e) {
      log::warn("frames not written: {}", e.what());
      m.ok = false;
    }
  }
}

EditOutputs::~EditOutputs() {
  if (finished_) return;
  std::error_code ec;
  for (const fs::path& p : previews_) fs::remove(p, ec);
  for (const fs::path& p : frames_) fs::remove(p, ec);
  for (auto it = created_dirs_.rbegin(); it != created_dirs_.rend(); ++it)
    if (fs::is_empty(*it, ec)) fs::remove(*it, ec);
}

double EditOutputs::mean_image_ms() const { return images_timed_ ? image_ms_ / images_timed_ : 0.0; }

void EditOutputs::snapshot(Edit& edit, bool preview, bool frame) {
  if (!options_.renders || !impl_->ok || (!preview && !frame)) return;
  const auto t0 = std::chrono::steady_clock::now();
  const int64_t it = edit.iteration();
  try {
    const std::vector<Image> tiles = impl_->views(edit.vertices(), impl_->normalised(edit.handle_positions()));
    if (preview) {
      const fs::path p = out_ / "previews" / fmt::format("iter_{:06d}.png", it);
      write_png(p, contact_sheet(tiles, 4));
      previews_.push_back(p);
      last_preview_ = it;
      // preview.png: a copy of the latest, renamed into place so a viewer never sees half a file.
      const fs::path latest = out_ / "preview.png", tmp = temporary_path_for(latest);
      std::error_code ec;
      fs::copy_file(p, tmp, fs::copy_options::overwrite_existing, ec);
      DRAGD3D_CHECK_AS(IoError, !ec, "{}: cannot write ({})", latest.string(), ec.message());
      commit_temporary(tmp, latest);
    }
    if (frame) {
      const fs::path p = out_ / "frames" / fmt::format("frame_{:06d}.png", frames_.size());
      write_png(p, contact_sheet(tiles, 2));
      frames_.push_back(p);
      last_frame_ = it;
    }
  } catch (const std::exception& e) {
    log::warn("iteration {}: previews and frames stop here: {}", it, e.what());
    impl_->ok = false;
    return;
  }
  image_ms_ += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  ++images_timed_;
}

void EditOutputs::on_iteration(Edit& edit, const json& log_line) {
  lines_.push_back(log_line);
  const int64_t it = edit.iteration();
  snapshot(edit, options_.preview_every > 0 && it % options_.preview_every == 0,
           options_.frame_every > 0 && it % options_.frame_every == 0);
}

void EditOutputs::remove_stale(const fs::path& dir, const std::string& prefix, const std::vector<fs::path>& keep) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return;
  std::vector<fs::path> stale;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const std::string name = e.path().filename().string();
    if (name.rfind(prefix, 0) == 0 && e.path().extension() == ".png" &&
        std::find(keep.begin(), keep.end(), e.path()) == keep.end())
      stale.push_back(e.path());
  }
  for (const fs::path& p : stale) fs::remove(p, ec);
}

void EditOutputs::make_video() {
  const fs::path video = out_ / "edit.mp4";
  const std::string pattern = (out_ / "frames" / kFramePattern).string();
  const std::string rate = fmt::format("{:g}", options_.frame_rate);
  const std::string ffmpeg = find_on_path("ffmpeg");
  if (ffmpeg.empty()) {
    if (!options_.quiet)
      log::info("ffmpeg is not on PATH: the {} frames are in {}; make the video with: ffmpeg -framerate {} -i '{}' "
                "-c:v libx264 -pix_fmt yuv420p '{}'",
                frames_.size(), (out_ / "frames").string(), rate, pattern, video.string());
    return;
  }
  const fs::path tmp = temporary_path_for(video), log_path = temporary_path_for(out_ / "ffmpeg.log");
  const std::vector<std::string> argv = {ffmpeg, "-nostdin", "-hide_banner", "-loglevel", "error", "-y",
                                         "-framerate", rate, "-start_number", "0", "-i", pattern,
                                         "-frames:v", std::to_string(frames_.size()),
                                         "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-c:v", "libx264",
                                         "-pix_fmt", "yuv420p", "-movflags", "+faststart", "-f", "mp4",
                                         tmp.string()};
  const int status = run_program(argv, log_path);
  const std::string detail = last_line(log_path);
  std::error_code ec;
  fs::remove(log_path, ec);
  if (status != 0 || !fs::is_regular_file(tmp, ec) || fs::file_size(tmp, ec) == 0) {
    fs::remove(tmp, ec);
    log::warn("edit.mp4 not written: ffmpeg {} failed{}{}; the frames are in {}", ffmpeg,
              status > 0 ? fmt::format(" (exit code {})", status) : std::string(), detail.empty() ? "" : ": " + detail,
              (out_ / "frames").string());
    return;
  }
  commit_temporary(tmp, video);
}

void EditOutputs::finish(Edit& edit, const Mesh& result, const json& summary, const json& resolved_spec,
                         bool partial) {
  Impl& m = *impl_;
  std::vector<ReportImage> images;
  if (options_.renders) {
    const int64_t it = edit.iteration();
    snapshot(edit, options_.preview_every > 0 && last_preview_ != it, options_.frame_every > 0 && last_frame_ != it);
    try {
      c10::AutoGradMode no_grad(false);
      // One framing for before and after: both fit.
      const std::vector<Camera> cams = frame_views(canonical_views(kViews, options_.final_resolution),
                                                   {m.input_n, apply_normalisation(result.V, m.normalisation)});
      const RenderResult rb = render_full(m.mesh, cams, preview_options());
      const RenderResult ra =
          render_full(m.mesh.with_positions(positions_tensor(result.V, m.normalisation)), cams, preview_options());
      std::vector<Image> before, after;
      for (size_t b = 0; b < cams.size(); ++b) {
        before.push_back(tensor_to_image(rb.image[static_cast<int64_t>(b)]));
        after.push_back(tensor_to_image(ra.image[static_cast<int64_t>(b)]));
      }
      write_png(out_ / "before.png", contact_sheet(before, 4));
      write_png(out_ / "after.png", contact_sheet(after, 4));
      const std::vector<Eigen::Vector3d> tracked = m.normalised(edit.handle_positions());
      for (size_t b = 0; b < cams.size(); ++b) {
        draw_markers(before[b], rb.rast, static_cast<int>(b), cams[b], m.rest_handles, m.targets);
        draw_markers(after[b], ra.rast, static_cast<int>(b), cams[b], tracked, m.targets);
      }
      before.insert(before.end(), after.begin(), after.end());
      write_png(out_ / "before_after.png", contact_sheet(before, 4));
      images.push_back({"before (top row) and after (bottom row): front, side, back, top; handles red, targets blue",
                        out_ / "before_after.png"});
    } catch (const IoError&) {
      throw;
    } catch (const std::exception& e) {
      log::warn("before/after images not written: {}", e.what());
    }
    if (!previews_.empty())
      images.push_back({fmt::format("latest preview, iteration {}: region light green, rigid faces blue", last_preview_),
                        out_ / "preview.png"});
    if (options_.preview_every > 0) remove_stale(out_ / "previews", "iter_", previews_);
    if (options_.frame_every > 0) {
      remove_stale(out_ / "frames", "frame_", frames_);
      if (!frames_.empty()) make_video();
    }
  }
  if (options_.report) {
    ReportData d;
    d.name = name_;
    d.prompt = prompt_;
    d.prior = prior_;
    d.status = partial ? "interrupted" : "done";
    d.iterations = lines_;
    d.summary = summary;
    d.resolved_spec = resolved_spec;
    d.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
    if (images_timed_)
      d.extra_timings.push_back(
          {fmt::format("preview / frame image (mean of {}, outside the iteration time)", images_timed_),
           mean_image_ms()});
    d.images = std::move(images);
    write_report_html(out_, d);
  }
  finished_ = true;
}

}  // namespace dragd3d
