// The server's jobs: each an edit (EditJob, nothing written while it runs) or an ARAP run on its
// own worker thread, with what the event streams need (the latest log line, the latest ROI
// positions, the prior's preview), the targets the browser sends while it runs (applied between
// iterations and recorded as the spec's target_schedule, so a saved spec replays the session),
// and cancellation — asked for, or because every event stream has been gone for the orphan
// timeout.
#pragma once

#include <array>
#include <Eigen/Core>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "dragd3d/deform/edit_spec.h"
#include "dragd3d/mesh/mesh.h"
#include "dragd3d/mesh/reference_check.h"

namespace dragd3d {
class EditJob;
}

namespace dragd3d::serve {

/// A job's state as the event streams and the API read it (copied under the job's lock).
struct JobSnapshot {
  std::string status;  ///< "loading", "running", "done", "stopped", "failed"
  std::string error;
  std::string resumed_from;     ///< the job whose parameters this edit started from ("": the rest pose)
  int64_t iteration = 0;        ///< iterations done
  uint64_t line_seq = 0;        ///< increases with every new log line
  nlohmann::json last_line;     ///< the latest iteration's log line (null before the first)
  nlohmann::json summary;       ///< the final line (null while running)
  uint64_t frame_seq = 0;       ///< increases with every new frame
  int64_t frame_iteration = -1;
  std::vector<float> roi_positions;  ///< #ROI×3, input frame
  uint64_t preview_seq = 0;
  int64_t preview_iteration = -1;
  std::string preview_png;
  std::vector<std::string> warnings;  ///< what the job logged as warnings (one line each, the first 50)
  bool outside_root = false;    ///< failed because the mesh names a file outside the root (HTTP 403)
  bool finished() const { return status == "done" || status == "stopped" || status == "failed"; }
};

class ServerJob {
 public:
  /// Starts the worker. `method` "edit" or "arap"; `resume_from` (may be null) a finished job
  /// whose parameters the edit starts from when the ROI is the same; `check` is asked before the
  /// mesh's material libraries and textures are opened.
  ServerJob(std::string id, std::string method, EditSpec spec, std::filesystem::path mesh_path,
            std::shared_ptr<ServerJob> resume_from, std::chrono::seconds orphan_timeout, ReferenceCheck check);
  ~ServerJob();  ///< cancels and joins
  ServerJob(const ServerJob&) = delete;
  ServerJob& operator=(const ServerJob&) = delete;

  const std::string& id() const { return id_; }
  const std::string& method() const { return method_; }
  const std::filesystem::path& mesh_path() const { return mesh_path_; }
  const EditSpec& spec() const { return spec_; }

  JobSnapshot snapshot() const;
  /// Waits until the state changes after `seen_line`/`seen_frame`/`seen_preview`, it finishes,
  /// or `timeout` passes.
  JobSnapshot wait(uint64_t seen_line, uint64_t seen_frame, uint64_t seen_preview,
                   std::chrono::milliseconds timeout) const;
  /// Blocks until the worker has finished.
  void join();

  /// Waits until the job is past loading (the ROI and handles are known) or finished, at most
  /// `timeout`; true when it is.
  bool wait_started(std::chrono::milliseconds timeout) const;
  /// ROI vertex indices (full mesh) in ROI order; the handle count; the iterations planned.
  std::vector<int> roi_vertices() const;
  int handle_count() const;

  /// New targets (input frame, one per handle): applied before the next iteration.
  /// \throw InvalidInput on a count mismatch, non-finite values or a finished job.
  void set_targets(const std::vector<Eigen::Vector3d>& targets);
  std::vector<Eigen::Vector3d> targets() const;
  /// The targets applied so far, as the spec's target_schedule.
  std::vector<TargetChange> target_schedule() const;
  /// The loss curve so far: [iteration, loss, max_handle_error_pct] of every iteration while
  /// there are at most kHistoryPoints, then of every 2nd, 4th, … (a page that opens its event
  /// stream late still plots the whole run: the stream's start event carries it).
  nlohmann::json history() const;
  static constexpr size_t kHistoryPoints = 2048;

  void cancel() { cancel_.store(true); }
  /// An event stream opened / closed (the orphan timeout counts from the last close).
  void stream_opened();
  void stream_closed();

  /// The whole mesh at the current (or final) state, input frame.
  Eigen::MatrixXd vertices() const;
  /// The rest mesh (as read).
  const Mesh& mesh() const;
  /// The resolved specification of the run (every default filled in). Only after start.
  nlohmann::json resolved_spec() const;
  /// The current deformation parameters (for "resume"); only when finished.
  const EditJob* edit_job() const { return job_.get(); }

 private:
  void work(std::shared_ptr<ServerJob> resume_from);
  void publish_frame(const Eigen::MatrixXd& roi_positions, int64_t iteration);
  bool orphaned() const;

  std::string id_, method_;
  EditSpec spec_;
  std::filesystem::path mesh_path_;
  std::chrono::seconds orphan_timeout_;
  ReferenceCheck check_;
  std::atomic<bool> cancel_{false};

  mutable std::mutex m_;
  mutable std::condition_variable cv_;
  JobSnapshot state_;
  bool started_ = false;
  std::vector<int> roi_vertices_;
  Mesh mesh_;                     // the rest mesh (set before started_)
  Eigen::MatrixXd vertices_;      // full mesh, latest frame or the final result
  std::vector<Eigen::Vector3d> targets_;
  std::optional<std::vector<Eigen::Vector3d>> pending_targets_;
  std::vector<TargetChange> schedule_;
  std::vector<std::array<double, 3>> history_;  // see history()
  int64_t history_stride_ = 1;
  nlohmann::json resolved_spec_;
  int streams_ = 0;
  std::chrono::steady_clock::time_point last_stream_ = std::chrono::steady_clock::now();
  bool target_changed_ = false;   // the next frame goes out at once
  std::chrono::steady_clock::time_point last_frame_{};

  std::unique_ptr<EditJob> job_;
  std::thread worker_;
};

/// The jobs of one server: ids, the one-job-per-mesh rule, the finished jobs kept for saving.
class JobRegistry {
 public:
  /// `check`: what every job asks before opening a file its mesh names.
  JobRegistry(std::chrono::seconds orphan_timeout, ReferenceCheck check)
      : orphan_timeout_(orphan_timeout), check_(std::move(check)) {}
  ~JobRegistry();

  /// \throw Conflict (409) when a job on the same mesh is loading or running.
  std::shared_ptr<ServerJob> start(const std::string& method, EditSpec spec, const std::filesystem::path& mesh_path,
                                   const std::string& resume);
  std::shared_ptr<ServerJob> find(const std::string& id) const;
  std::vector<std::shared_ptr<ServerJob>> all() const;

 private:
  std::chrono::seconds orphan_timeout_;
  ReferenceCheck check_;
  mutable std::mutex m_;
  std::map<std::string, std::shared_ptr<ServerJob>> jobs_;
  std::vector<std::string> order_;
  uint64_t next_ = 1;
};

/// A request that conflicts with a running job (HTTP 409).
struct Conflict : std::runtime_error {
  using std::runtime_error::runtime_error;
};

}  // namespace dragd3d::serve
