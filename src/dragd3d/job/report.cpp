#include "dragd3d/job/report.h"

#include <spdlog/fmt/fmt.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iterator>
#include <limits>
#include <map>
#include <sstream>

#include "dragd3d/core/atomic_file.h"

namespace dragd3d {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

std::string dump(const json& j, int indent = -1) {
  return j.dump(indent, ' ', false, json::error_handler_t::replace);
}

std::string number(double v) {
  if (!std::isfinite(v)) return std::isnan(v) ? "NaN" : (v > 0 ? "inf" : "-inf");
  return fmt::format("{:.6g}", v);
}

double get_number(const json& j, const char* key, double fallback = std::numeric_limits<double>::quiet_NaN()) {
  if (!j.is_object()) return fallback;
  const auto it = j.find(key);
  return it != j.end() && it->is_number() ? it->get<double>() : fallback;
}

std::string get_string(const json& j, const char* key) {
  if (!j.is_object()) return {};
  const auto it = j.find(key);
  return it != j.end() && it->is_string() ? it->get<std::string>() : std::string();
}

// A step of 1, 2 or 5 × 10^k close to `raw`.
double nice_step(double raw) {
  if (!(raw > 0) || !std::isfinite(raw)) return 1;
  const double p = std::pow(10.0, std::floor(std::log10(raw)));
  const double f = raw / p;
  return (f < 1.5 ? 1 : f < 3.5 ? 2 : f < 7.5 ? 5 : 10) * p;
}

std::string tick_label(double v) { return fmt::format("{:.3g}", v); }

// "0–12, 40, 100–1500": the x values of the runs of consecutive points where `flag` holds (the
// first `max_runs` runs, then how many more).
std::string runs_of(const std::vector<double>& x, const std::vector<bool>& flag, size_t max_runs = 4) {
  std::vector<std::string> runs;
  size_t total = 0;
  for (size_t i = 0; i < flag.size();) {
    if (!flag[i]) {
      ++i;
      continue;
    }
    size_t j = i;
    while (j + 1 < flag.size() && flag[j + 1]) ++j;
    if (++total <= max_runs)
      runs.push_back(i == j ? tick_label(x[i]) : fmt::format("{}–{}", tick_label(x[i]), tick_label(x[j])));
    i = j + 1;
  }
  std::string s;
  for (size_t k = 0; k < runs.size(); ++k) s += (k ? ", " : "") + runs[k];
  if (total > runs.size()) s += fmt::format(" and {} more", total - runs.size());
  return s;
}

}  // namespace

double log_axis_zero_level(const std::vector<double>& y) {
  double ymin = std::numeric_limits<double>::infinity(), ymax = -ymin;
  for (double v : y)
    if (std::isfinite(v)) ymin = std::min(ymin, v), ymax = std::max(ymax, v);
  if (!(ymin >= 0) || !(ymax > 0)) return -1;  // negatives (or nothing positive): a linear axis
  const double zero = ymax * kReportZeroRelative;
  double pmin = std::numeric_limits<double>::infinity();
  for (double v : y)
    if (std::isfinite(v) && v > zero) pmin = std::min(pmin, v);
  return ymax / pmin >= 100 ? zero : -1;
}

namespace {

// One small line chart: x = iteration, y = the series' values (log scale when they are
// non-negative and their positive values span at least two decades). On a log axis, the values
// that are 0 (or rounding residues, see log_axis_zero_level) sit on the axis' lower edge and a
// note below the chart says at which iterations; the axis spans the positive values only.
std::string svg_chart(const std::string& title, const std::vector<double>& x, const std::vector<double>& y) {
  constexpr double W = 340, L = 62, R = 14, T = 26, B = 36;
  constexpr double ph = 210 - T - B;
  const double pw = W - L - R;
  std::vector<size_t> keep = decimate_series(y);
  keep.erase(std::remove_if(keep.begin(), keep.end(), [&](size_t i) { return !std::isfinite(y[i]); }), keep.end());

  const double zero_level = keep.empty() ? -1 : log_axis_zero_level(y);
  const bool log_scale = zero_level >= 0;
  std::vector<bool> is_zero(y.size(), false);
  bool any_zero = false;
  if (log_scale)
    for (size_t i = 0; i < y.size(); ++i) any_zero |= is_zero[i] = std::isfinite(y[i]) && y[i] <= zero_level;
  const double H = any_zero ? 210 + 14 : 210;

  std::string s = fmt::format(
      "<svg class=\"chart\" width=\"{0}\" height=\"{1}\" viewBox=\"0 0 {0} {1}\" "
      "role=\"img\" aria-label=\"{2}\">\n<text x=\"{3}\" y=\"16\" class=\"title\">{2}</text>\n",
      W, H, html_escape(title), L);
  if (keep.empty()) return s + fmt::format("<text x=\"{}\" y=\"{}\" class=\"note\">no finite values</text>\n</svg>\n", L, T + ph / 2);

  double ymin = std::numeric_limits<double>::infinity(), ymax = -ymin;
  for (size_t i : keep)
    if (!is_zero[i]) ymin = std::min(ymin, y[i]), ymax = std::max(ymax, y[i]);
  double x0 = x[keep.front()], x1 = x[keep.back()];
  if (x1 <= x0) x1 = x0 + 1;

  double lo, hi;  // axis range, in log10 units for a log scale
  std::vector<double> ticks;
  if (log_scale) {
    lo = std::floor(std::log10(ymin));
    hi = std::ceil(std::log10(ymax));
    if (hi <= lo) hi = lo + 1;
    const int every = static_cast<int>(std::ceil((hi - lo) / 6));
    for (double e = lo; e <= hi + 1e-9; e += every) ticks.push_back(e);
  } else {
    if (ymax == ymin) {
      const double span = ymin != 0 ? std::abs(ymin) * 0.1 : 1;
      ymin = ymin == 0 ? 0 : ymin - span;
      ymax += span;
    }
    const double step = nice_step((ymax - ymin) / 4);
    lo = std::floor(ymin / step) * step;
    hi = std::ceil(ymax / step) * step;
    for (int k = 0; lo + k * step <= hi + step * 1e-9; ++k) {
      const double t = lo + k * step;
      ticks.push_back(std::abs(t) < step * 1e-9 ? 0.0 : t);
    }
  }
  auto px = [&](double v) { return L + (v - x0) / (x1 - x0) * pw; };
  auto py = [&](double v) {
    const double u = log_scale ? (v <= zero_level ? lo : std::log10(v)) : v;
    return T + ph - (u - lo) / (hi - lo) * ph;
  };

  s += fmt::format("<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" class=\"frame\"/>\n", L, T, pw, ph);
  for (double t : ticks) {
    const double yy = T + ph - (t - lo) / (hi - lo) * ph;
    s += fmt::format(
        "<line x1=\"{0}\" y1=\"{1:.1f}\" x2=\"{2}\" y2=\"{1:.1f}\" class=\"grid\"/>"
        "<text x=\"{3}\" y=\"{4:.1f}\" class=\"ytick\">{5}</text>\n",
        L, yy, L + pw, L - 4, yy + 4, log_scale ? tick_label(std::pow(10.0, t)) : tick_label(t));
  }
  const double xstep = std::max(1.0, nice_step((x1 - x0) / 4));
  for (double t = std::ceil(x0 / xstep) * xstep; t <= x1 + 1e-9; t += xstep) {
    const double xx = px(t);
    s += fmt::format(
        "<line x1=\"{0:.1f}\" y1=\"{1}\" x2=\"{0:.1f}\" y2=\"{2}\" class=\"tick\"/>"
        "<text x=\"{0:.1f}\" y=\"{3}\" class=\"xtick\">{4}</text>\n",
        xx, T + ph, T + ph + 4, T + ph + 16, tick_label(t));
  }
  s += fmt::format("<text x=\"{}\" y=\"{}\" class=\"xlabel\">iteration{}</text>\n", L + pw / 2, T + ph + B - 4,
                   log_scale ? " (log y)" : "");
  if (any_zero)
    s += fmt::format("<text x=\"{}\" y=\"{}\" class=\"note zeros\">0 at iterations {} (on the lower edge)</text>\n", L,
                     H - 4, runs_of(x, is_zero));
  s += "<polyline class=\"series\" points=\"";
  for (size_t k = 0; k < keep.size(); ++k)
    s += fmt::format("{}{:.1f},{:.1f}", k ? " " : "", px(x[keep[k]]), py(y[keep[k]]));
  s += "\"/>\n</svg>\n";
  return s;
}

struct Series {
  const char* key;
  const char* title;
};
constexpr Series kSeries[] = {{"loss", "total loss (weighted)"},
                              {"user", "L_user (handles)"},
                              {"reg", "L_reg (regulariser)"},
                              {"boundary", "L_bd (boundary)"},
                              {"prior", "prior"},
                              {"max_handle_error_pct", "max handle error (% of diagonal)"}};

std::string charts(const std::vector<json>& lines) {
  std::vector<double> x;
  for (size_t i = 0; i < lines.size(); ++i) x.push_back(get_number(lines[i], "iteration", static_cast<double>(i)));
  std::string s;
  for (const Series& ser : kSeries) {
    bool any = false;
    std::vector<double> y;
    for (const json& l : lines) {
      y.push_back(get_number(l, ser.key));
      any |= l.is_object() && l.contains(ser.key);
    }
    if (any) s += svg_chart(ser.title, x, y);
  }
  return s.empty() ? "<p class=\"note\">No iterations were logged.</p>\n" : "<div class=\"charts\">\n" + s + "</div>\n";
}

std::string timings(const ReportData& d) {
  // The first iteration pays one-off costs (allocation, lazy initialisation): left out of the means
  // when there are others.
  const size_t first = d.iterations.size() > 1 ? 1 : 0;
  double ms_sum = 0;
  size_t ms_n = 0;
  std::vector<std::string> order = {"render", "vae_encode", "unet", "backward", "poisson", "optimiser"};
  std::map<std::string, std::pair<double, size_t>> stage;  // key → (sum, count)
  for (size_t i = first; i < d.iterations.size(); ++i) {
    const json& l = d.iterations[i];
    const double ms = get_number(l, "ms");
    if (std::isfinite(ms)) ms_sum += ms, ++ms_n;
    if (!l.is_object() || !l.contains("stages") || !l["stages"].is_object()) continue;
    for (const auto& [k, v] : l["stages"].items()) {
      if (!v.is_number()) continue;
      auto& acc = stage[k];
      acc.first += v.get<double>();
      ++acc.second;
      if (std::find(order.begin(), order.end(), k) == order.end()) order.push_back(k);
    }
  }
  std::string s;
  const size_t counted = d.iterations.size() - first;
  const double mean_ms = ms_n ? ms_sum / static_cast<double>(ms_n) : std::numeric_limits<double>::quiet_NaN();
  if (stage.empty()) {
    s += "<p class=\"note\">No per-stage timings in the log (geometry-only runs log the iteration time only).</p>\n";
  } else {
    s += fmt::format(
        "<table class=\"stages\">\n<tr><th>stage</th><th>mean ms</th><th>share of the iteration</th>"
        "<th>iterations</th></tr>\n");
    double accounted = 0;
    for (const std::string& k : order) {
      const auto it = stage.find(k);
      if (it == stage.end()) continue;
      const double mean = it->second.first / static_cast<double>(it->second.second);
      // Share of the total iteration time over the same iterations (a stage logged on only some
      // iterations counts as 0 on the others).
      const double share = ms_sum > 0 ? 100.0 * it->second.first / ms_sum : std::numeric_limits<double>::quiet_NaN();
      accounted += it->second.first;
      s += fmt::format("<tr><td>{}</td><td>{:.3f}</td><td>{:.1f}%</td><td>{}</td></tr>\n", html_escape(k), mean, share,
                       it->second.second);
    }
    if (ms_sum > accounted && ms_n)
      s += fmt::format("<tr><td>other</td><td>{:.3f}</td><td>{:.1f}%</td><td>{}</td></tr>\n",
                       (ms_sum - accounted) / static_cast<double>(ms_n), 100.0 * (ms_sum - accounted) / ms_sum, ms_n);
    s += "</table>\n";
  }
  s += "<table class=\"totals\">\n";
  if (ms_n)
    s += fmt::format("<tr><th>iteration (mean{})</th><td>{:.3f} ms</td></tr>\n",
                     first ? fmt::format(" of {}, the first left out", counted) : std::string(), mean_ms);
  for (const auto& [label, ms] : d.extra_timings)
    s += fmt::format("<tr><th>{}</th><td>{:.3f} ms</td></tr>\n", html_escape(label), ms);
  if (d.wall_seconds >= 0) s += fmt::format("<tr><th>wall time</th><td>{:.2f} s</td></tr>\n", d.wall_seconds);
  return s + "</table>\n";
}

std::string summary_table(const ReportData& d) {
  const json& sm = d.summary;
  if (!sm.is_object()) return "<p class=\"note\">No summary line (the run did not finish).</p>\n";
  std::string s = "<table class=\"summary\">\n";
  auto row = [&](const std::string& label, const std::string& value) {
    s += fmt::format("<tr><th>{}</th><td>{}</td></tr>\n", html_escape(label), html_escape(value));
  };
  const std::pair<const char*, const char*> keys[] = {
      {"loss", "total loss (weighted)"}, {"user", "L_user"}, {"reg", "L_reg"}, {"boundary", "L_bd"},
      {"prior", "prior"}, {"max_handle_error", "max handle error (mesh units)"},
      {"max_handle_error_pct", "max handle error (% of diagonal)"}, {"flipped_faces", "flipped faces"},
      {"roi_faces", "region faces"}, {"iterations_done", "iterations done"}};
  for (const auto& [k, label] : keys)
    if (sm.contains(k) && sm[k].is_number()) row(label, number(sm[k].get<double>()));
  if (sm.contains("partial") && sm["partial"].is_boolean()) row("interrupted", sm["partial"].get<bool>() ? "yes" : "no");
  s += "</table>\n";
  return s;
}

std::string image_block(const ReportImage& img) {
  std::ifstream in(img.path, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (!in.good() && !in.eof()) bytes.clear();
  if (bytes.size() < 8 || bytes.compare(0, 8, "\x89PNG\r\n\x1a\n") != 0)
    return fmt::format("<p class=\"note\">{}: not available ({}).</p>\n", html_escape(img.caption),
                       html_escape(img.path.filename().string()));
  return fmt::format(
      "<figure><img src=\"data:image/png;base64,{}\" alt=\"{}\"><figcaption>{} ({})</figcaption></figure>\n",
      base64_encode(bytes), html_escape(img.caption), html_escape(img.caption), html_escape(img.path.filename().string()));
}

constexpr const char* kStyle = R"(body{font-family:system-ui,-apple-system,"Segoe UI",sans-serif;margin:1.5em auto;max-width:1600px;padding:0 1em;color:#222}
h1{font-size:1.5em}h2{font-size:1.15em;margin-top:1.6em;border-bottom:1px solid #ddd}
.status{font-size:.7em;padding:.15em .5em;border-radius:.3em;vertical-align:middle;color:#fff}
.status.done{background:#2a7d2a}.status.interrupted{background:#b36b00}
table{border-collapse:collapse}th,td{padding:.2em .8em;text-align:left;border-bottom:1px solid #eee}
td{font-variant-numeric:tabular-nums}table.stages td:nth-child(n+2){text-align:right}
figure{margin:.5em 0}img{max-width:100%;border:1px solid #ddd}figcaption{color:#666;font-size:.9em}
.charts{display:flex;flex-wrap:wrap;gap:.5em}.note{color:#666}
svg.chart{background:#fff;border:1px solid #eee}svg .title{font-size:13px;font-weight:600}
svg text{font-size:10px;fill:#333}svg .ytick{text-anchor:end}svg .xtick,svg .xlabel{text-anchor:middle}
svg .frame{fill:none;stroke:#999}svg .grid{stroke:#eee}svg .tick{stroke:#999}
svg .series{fill:none;stroke:#1f5fbf;stroke-width:1.3}
pre{background:#f6f6f6;padding:.8em;overflow:auto;font-size:.85em;max-height:40em})";

}  // namespace

std::string html_escape(const std::string& text) {
  std::string out;
  out.reserve(text.size());
  for (char c : text) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&#39;"; break;
      default: out += c;
    }
  }
  return out;
}

std::string base64_encode(const std::string& bytes) {
  static constexpr char kAlphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((bytes.size() + 2) / 3 * 4);
  size_t i = 0;
  for (; i + 2 < bytes.size(); i += 3) {
    const unsigned v = static_cast<unsigned char>(bytes[i]) << 16 | static_cast<unsigned char>(bytes[i + 1]) << 8 |
                       static_cast<unsigned char>(bytes[i + 2]);
    out += kAlphabet[v >> 18 & 63];
    out += kAlphabet[v >> 12 & 63];
    out += kAlphabet[v >> 6 & 63];
    out += kAlphabet[v & 63];
  }
  if (i < bytes.size()) {
    const bool two = i + 1 < bytes.size();
    const unsigned v = static_cast<unsigned char>(bytes[i]) << 16 | (two ? static_cast<unsigned char>(bytes[i + 1]) << 8 : 0u);
    out += kAlphabet[v >> 18 & 63];
    out += kAlphabet[v >> 12 & 63];
    out += two ? kAlphabet[v >> 6 & 63] : '=';
    out += '=';
  }
  return out;
}

std::vector<size_t> decimate_series(const std::vector<double>& values, int max_points) {
  const size_t n = values.size();
  std::vector<size_t> keep;
  if (n <= static_cast<size_t>(std::max(max_points, 2))) {
    for (size_t i = 0; i < n; ++i) keep.push_back(i);
    return keep;
  }
  const size_t buckets = static_cast<size_t>(std::max(1, (max_points - 2) / 2));
  keep.push_back(0);
  // Buckets cover the interior points 1 .. n−2.
  const size_t interior = n - 2;
  for (size_t b = 0; b < buckets; ++b) {
    const size_t begin = 1 + b * interior / buckets, end = 1 + (b + 1) * interior / buckets;
    size_t lo = n, hi = n;
    for (size_t i = begin; i < end; ++i) {
      if (!std::isfinite(values[i])) continue;
      if (lo == n || values[i] < values[lo]) lo = i;
      if (hi == n || values[i] > values[hi]) hi = i;
    }
    if (lo == n) continue;
    keep.push_back(std::min(lo, hi));
    if (hi != lo) keep.push_back(std::max(lo, hi));
  }
  keep.push_back(n - 1);
  return keep;
}

std::string report_html(const ReportData& d) {
  const json& spec = d.resolved_spec;
  const std::string status = d.status.empty() ? "done" : d.status;
  std::string s = fmt::format(
      "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>dragd3d edit: {0}</title>\n"
      "<style>\n{1}\n</style>\n</head>\n<body>\n<h1>dragd3d edit: {0} <span class=\"status {2}\">{2}</span></h1>\n",
      html_escape(d.name), kStyle, html_escape(status));

  s += "<table class=\"meta\">\n";
  auto meta = [&](const char* label, const std::string& value) {
    s += fmt::format("<tr><th>{}</th><td>{}</td></tr>\n", label, value);
  };
  meta("prompt", d.prompt.empty() ? "<span class=\"note\">(none)</span>" : html_escape(d.prompt));
  if (const std::string neg = get_string(spec, "negative_prompt"); !neg.empty()) meta("negative prompt", html_escape(neg));
  meta("prior", html_escape(d.prior));
  if (d.prior != "none")
    if (const std::string model = get_string(spec, "model"); !model.empty()) meta("model", html_escape(model));
  if (const std::string mesh = get_string(spec, "mesh"); !mesh.empty()) meta("mesh", html_escape(mesh));
  if (d.summary.is_object() && d.summary.contains("iterations_done"))
    meta("iterations", html_escape(fmt::format("{} of {}", dump(d.summary["iterations_done"]),
                                               spec.is_object() && spec.contains("iterations")
                                                   ? dump(spec["iterations"])
                                                   : std::string("?"))));
  if (d.wall_seconds >= 0) meta("wall time", fmt::format("{:.2f} s", d.wall_seconds));
  s += "</table>\n";

  s += "<h2>Before and after</h2>\n";  // then the latest preview, when given
  if (d.images.empty()) s += "<p class=\"note\">No images (run without --no-renders to get them).</p>\n";
  for (const ReportImage& img : d.images) s += image_block(img);

  s += "<h2>Summary</h2>\n" + summary_table(d);
  s += "<h2>Loss curves</h2>\n" + charts(d.iterations);
  s += "<h2>Per-stage timings</h2>\n" + timings(d);
  s += "<h2>Resolved specification</h2>\n";
  s += spec.is_null() ? std::string("<p class=\"note\">Not available.</p>\n")
                      : "<pre>" + html_escape(dump(spec, 1)) + "</pre>\n";
  return s + "</body>\n</html>\n";
}

void write_report_html(const fs::path& out_dir, const ReportData& data) {
  write_text_atomic(out_dir / "report.html", report_html(data));
}

}  // namespace dragd3d
