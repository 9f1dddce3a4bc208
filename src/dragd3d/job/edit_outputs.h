// What `dragd3d edit` writes for the user to look at, beside the mesh and log.jsonl:
//  - previews/iter_NNNNNN.png every `preview_every` iterations, and preview.png = the latest: the
//    canonical views (front, side, back, top) of the current mesh in one row, with overlays
//    (region light green and rigid faces blue as faint tints, current handle points red, targets
//    blue, a line from each handle to its target);
//  - frames/frame_NNNNNN.png every `frame_every` iterations (the same views as a 2×2 sheet,
//    numbered consecutively from the rest state), and edit.mp4 made from them by ffmpeg when it
//    is on PATH;
//  - before.png / after.png (canonical views of the input and the result) and before_after.png
//    (input on the top row, result below, handle and target markers);
//  - report.html (report.h) at the end, also after an interrupted run.
// Rendering problems are warnings: an edit never fails because of a preview.
#pragma once

#include <Eigen/Core>
#include <chrono>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "dragd3d/deform/edit.h"
#include "dragd3d/deform/edit_spec.h"
#include "dragd3d/mesh/mesh.h"

namespace dragd3d {

struct EditOutputOptions {
  int preview_every = 100;      ///< iterations between previews (0: none)
  int frame_every = 0;          ///< iterations between frames (0: none)
  int preview_resolution = 256; ///< pixels per view of previews and frames
  int final_resolution = 384;   ///< pixels per view of before.png, after.png, before_after.png
  double frame_rate = 10;       ///< edit.mp4's frames per second
  bool renders = true;          ///< false: no images at all (previews, frames, before/after, video)
  bool report = true;           ///< write report.html
  bool quiet = false;           ///< no info lines
};

class EditOutputs {
 public:
  /// Prepares the overlays and renders frame 0 (the rest state) when frames are on.
  /// `out_dir` must exist; `input` is the mesh the edit started from; `edit` is the running edit.
  EditOutputs(const std::filesystem::path& out_dir, const Mesh& input, const EditSpec& spec,
              const ResolvedEdit& resolved, const Edit& edit, EditOutputOptions options);
  /// Removes the previews and frames this run wrote unless finish() ran (a failed run leaves no
  /// partial output).
  ~EditOutputs();
  EditOutputs(const EditOutputs&) = delete;
  EditOutputs& operator=(const EditOutputs&) = delete;

  /// After each edit.step(): keeps `log_line` (the iteration's log.jsonl line) for the report
  /// and writes a preview / frame when edit.iteration() is a multiple of preview_every /
  /// frame_every. Prints nothing (the progress line stays intact) except a warning when a render
  /// fails, after which previews and frames stop.
  void on_iteration(Edit& edit, const nlohmann::json& log_line);

  /// At the end of the run (complete or interrupted): a last preview and frame of the final state
  /// when the schedule did not just write one, before.png, after.png, before_after.png, edit.mp4
  /// (when frames were written and ffmpeg is on PATH), then report.html. Stale previews/frames of
  /// an earlier run in the same folder are removed. `result` is the output mesh, `summary` the
  /// final log line, `resolved_spec` spec.resolved.json's content. The report's wall time runs
  /// from this object's construction (just before the loop) to the report.
  /// \throw IoError when a file cannot be written (the output folder is the problem).
  void finish(Edit& edit, const Mesh& result, const nlohmann::json& summary, const nlohmann::json& resolved_spec,
              bool partial);

  /// Previews and frames written so far (mean render + write time in `mean_image_ms`).
  int previews_written() const { return static_cast<int>(previews_.size()); }
  int frames_written() const { return static_cast<int>(frames_.size()); }
  double mean_image_ms() const;

 private:
  struct Impl;
  void snapshot(Edit& edit, bool preview, bool frame);
  void make_video();
  void remove_stale(const std::filesystem::path& dir, const std::string& prefix,
                    const std::vector<std::filesystem::path>& keep);

  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
  std::filesystem::path out_;
  EditOutputOptions options_;
  std::string name_, prompt_, prior_;
  std::unique_ptr<Impl> impl_;
  std::vector<nlohmann::json> lines_;
  std::vector<std::filesystem::path> previews_, frames_;
  std::vector<std::filesystem::path> created_dirs_;
  int64_t last_preview_ = -1, last_frame_ = -1;
  double image_ms_ = 0;
  int images_timed_ = 0;
  bool finished_ = false;
};

}  // namespace dragd3d
