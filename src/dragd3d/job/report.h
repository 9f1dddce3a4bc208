// report.html for `dragd3d edit`: one self-contained HTML file (no external URLs; images embedded
// as data:image/png;base64) from which an edit can be judged: the spec's name, prompt, prior and
// status, the before/after sheet, the latest preview, loss curves as inline SVG, per-stage
// timings, the final summary and the resolved specification.
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace dragd3d {

/// An image the report embeds, with its caption.
struct ReportImage {
  std::string caption;
  std::filesystem::path path;  ///< a PNG; a missing or unreadable file is left out with a note
};

/// Everything the report shows. Fields that are empty are left out of the page.
struct ReportData {
  std::string name;    ///< the specification's name (the title)
  std::string prompt;  ///< the text prompt (may be empty)
  std::string prior;   ///< "dds", "sds" or "none"
  std::string status;  ///< "done" or "interrupted"
  /// The per-iteration log lines (log.jsonl without the summary line): "iteration", "loss",
  /// "user", "reg", "boundary", "prior", "max_handle_error", "max_handle_error_pct", "lr", "ms",
  /// and optionally "stages": {"render": ms, "vae_encode": ms, ...} with any subset of keys.
  std::vector<nlohmann::json> iterations;
  nlohmann::json summary;        ///< the final log line (object), or null
  nlohmann::json resolved_spec;  ///< spec.resolved.json's content (object), or null
  double wall_seconds = -1;      ///< the run's wall time (seconds), < 0: unknown
  /// Extra timing rows shown below the stage table, e.g. {"previews (12)", 41.3}: label, mean ms.
  std::vector<std::pair<std::string, double>> extra_timings;
  std::vector<ReportImage> images;  ///< in page order (before/after first, then the preview)
};

/// Most points drawn per loss curve: longer series are reduced to the minimum and maximum of
/// each of kReportMaxPoints / 2 consecutive buckets, so spikes stay visible.
inline constexpr int kReportMaxPoints = 500;

/// On a log axis, values at or below this fraction of a series' maximum count as 0 (rounding
/// residues such as 1e-31 of an L_bd that is 0 in exact arithmetic).
inline constexpr double kReportZeroRelative = 1e-12;

/// The level at or below which a series' values are drawn as 0 on a log axis (its maximum ×
/// kReportZeroRelative), or −1 when the series gets a linear axis: a negative value, nothing
/// positive, or positive values (those above the level) spanning less than two decades.
double log_axis_zero_level(const std::vector<double>& y);

/// The page as a string. Every text from the data (name, prompt, spec) is HTML-escaped.
std::string report_html(const ReportData& data);

/// Writes report_html(data) to out_dir / "report.html" atomically. \throw IoError on failure.
void write_report_html(const std::filesystem::path& out_dir, const ReportData& data);

/// `text` with &, <, >, " and ' replaced by entities.
std::string html_escape(const std::string& text);

/// Standard base64 (RFC 4648, with padding).
std::string base64_encode(const std::string& bytes);

/// Indices of the points kept when a series of `n` points is drawn with at most `max_points`:
/// all when n ≤ max_points, else the first and last point plus each bucket's minimum and maximum
/// of `values` (non-finite values never chosen), in increasing order.
std::vector<size_t> decimate_series(const std::vector<double>& values, int max_points = kReportMaxPoints);

}  // namespace dragd3d
