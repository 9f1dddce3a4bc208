#include "batch_summary.h"

#include <fmt/format.h>

#include <cmath>
#include <fstream>
#include <map>
#include <sstream>

#include "dragd3d/core/atomic_file.h"
#include "dragd3d/job/report.h"

namespace dragd3d::app {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// The headline metrics: column title, CSV name, JSON pointer into metrics.json, digits shown.
struct Column {
  const char* title;
  const char* csv;
  const char* pointer;
  int digits;
};
const Column kColumns[] = {
    {"handle err %", "max_handle_error_pct", "/handle_error/max_pct", 3},
    {"flips", "flipped_faces", "/flipped_faces/count", 0},
    {"area dist", "area_distortion_mean", "/distortion/area/mean", 4},
    {"conf p95", "conformal_distortion_p95", "/distortion/conformal/p95", 4},
    {"rigid dev", "rigid_max_isometry_deviation", "/rigid/max_isometry_deviation", 4},
    {"self-int +", "self_intersections_created", "/self_intersections/created", 0},
    {"volume Δ", "volume_change", "/volume/change", 4},
    {"outside max", "max_outside_displacement", "/outside_region/max_displacement", 3},
};

json metric(const json& metrics, const char* pointer) {
  const json::json_pointer p(pointer);
  return metrics.is_object() && metrics.contains(p) ? metrics.at(p) : json(nullptr);
}

std::string number(const json& v, int digits) {
  if (!v.is_number()) return "";
  const double x = v.get<double>();
  if (digits == 0) return fmt::format("{}", static_cast<long long>(std::llround(x)));
  return fmt::format("{:.{}g}", x, digits);
}

std::string csv_field(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string q = "\"";
  for (char c : s) q += c == '"' ? std::string("\"\"") : std::string(1, c);
  return q + "\"";
}

std::string read_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

int status_rank(const std::string& s) {
  return s == "failed" ? 0 : s == "incomplete" || s == "interrupted" ? 1 : s == "pending" ? 2 : 3;
}

}  // namespace

json collect_batch_summary(const BatchManifest& m, const BatchOptions& o) {
  json runs = json::array();
  std::map<std::string, int> counts;
  for (int i = 0; i < m.num_runs(); ++i) {
    const BatchRun r = m.run(i);
    const json marker = read_run_marker(o, r);
    json row{{"index", i}, {"case", r.case_->name}, {"method", r.method->name}};
    if (marker.is_null()) {
      const bool started = fs::exists(o.out / r.folder() / "run.started");
      row["status"] = started ? "incomplete" : "pending";
      row["error"] = started ? json("started but did not finish (killed, or still running)") : json(nullptr);
      row["output"] = nullptr;
      row["seconds"] = nullptr;
      row["metrics"] = nullptr;
    } else {
      for (const char* k : {"status", "error", "output", "seconds", "metrics", "report", "thumbnail", "iterations",
                            "host", "finished"})
        if (marker.contains(k)) row[k] = marker[k];
      for (const char* k : {"error", "output", "seconds", "metrics"})
        if (!row.contains(k)) row[k] = nullptr;
    }
    ++counts[row["status"].get<std::string>()];
    runs.push_back(std::move(row));
  }
  // Runs that are not done first (failed, incomplete, pending), each group in run order.
  std::vector<json> rows(runs.begin(), runs.end());
  std::stable_sort(rows.begin(), rows.end(), [](const json& a, const json& b) {
    return status_rank(a["status"]) < status_rank(b["status"]);
  });
  runs = json(rows);
  json cases = json::array(), methods = json::array();
  for (const BatchCase& c : m.cases) cases.push_back(c.name);
  for (const BatchMethod& x : m.methods) methods.push_back(x.name);
  return json{{"manifest", m.path.string()}, {"out", o.out.string()}, {"cases", cases}, {"methods", methods},
              {"counts", counts}, {"runs", runs}};
}

std::string batch_summary_csv(const json& summary) {
  // Fields are appended one by one (GCC 12 warns, wrongly, about "," + std::string temporaries).
  std::string out;
  auto line = [&out](const std::vector<std::string>& fields) {
    for (size_t i = 0; i < fields.size(); ++i) {
      if (i) out += ',';
      out += fields[i];
    }
    out += '\n';
  };
  auto text = [](const json& v) { return v.is_string() ? csv_field(v.get<std::string>()) : std::string(); };
  std::vector<std::string> head = {"case", "method", "status", "seconds"};
  for (const Column& c : kColumns) head.push_back(c.csv);
  head.insert(head.end(), {"output", "error"});
  line(head);
  for (const json& r : summary["runs"]) {
    std::vector<std::string> f = {text(r["case"]), text(r["method"]), text(r["status"]), number(r["seconds"], 6)};
    for (const Column& c : kColumns) f.push_back(number(metric(r["metrics"], c.pointer), c.digits == 0 ? 0 : 10));
    f.push_back(text(r["output"]));
    f.push_back(text(r["error"]));
    line(f);
  }
  return out;
}

std::string batch_summary_html(const json& summary, const BatchOptions& o) {
  const json& runs = summary["runs"];
  const std::vector<std::string> methods = summary["methods"].get<std::vector<std::string>>();
  const std::vector<std::string> cases = summary["cases"].get<std::vector<std::string>>();
  std::map<std::pair<std::string, std::string>, const json*> cell;
  for (const json& r : runs) cell[{r["case"], r["method"]}] = &r;

  std::string h;
  h += "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>dragd3d batch summary</title>\n<style>\n"
       "body{font:13px system-ui,sans-serif;margin:20px;color:#222}h1{font-size:20px}"
       "table{border-collapse:collapse}th,td{border:1px solid #ccc;padding:3px 6px;text-align:right;vertical-align:top}"
       "th{background:#f3f3f3;cursor:pointer;user-select:none}th.group{text-align:center;cursor:default}"
       "td.case,th.case{text-align:left;font-weight:600;position:sticky;left:0;background:#fff;z-index:1}"
       "td.thumb{padding:2px}img.thumb{display:block;width:200px}td.run{text-align:left;white-space:nowrap}"
       ".failed{color:#b00020}.incomplete,.pending{color:#a05a00}.done{color:#1b7f2a}"
       "ul.failures li{margin:2px 0}.note{color:#666}\n</style></head><body>\n";
  h += "<h1>dragd3d batch: " + html_escape(fs::path(summary["manifest"].get<std::string>()).filename().string()) +
       "</h1>\n<p class=\"note\">" + std::to_string(cases.size()) + " case(s) × " + std::to_string(methods.size()) +
       " method(s):";
  for (const auto& [status, n] : summary["counts"].items()) h += " " + std::to_string(n.get<int>()) + " " + status;
  h += ". Pictures: input | result, from the view that shows the handles' motion best. Click a column title to sort.</p>\n";

  // Failures first, each with its one-line error.
  std::vector<const json*> bad;
  for (const json& r : runs)
    if (r["status"] != "done") bad.push_back(&r);
  std::stable_sort(bad.begin(), bad.end(), [](const json* a, const json* b) {
    return status_rank((*a)["status"]) < status_rank((*b)["status"]);
  });
  if (!bad.empty()) {
    h += "<h2>Not done</h2>\n<ul class=\"failures\">\n";
    for (const json* r : bad) {
      const std::string st = (*r)["status"];
      h += "<li><span class=\"" + st + "\">" + st + "</span> <b>" + html_escape((*r)["case"]) + " / " +
           html_escape((*r)["method"]) + "</b>";
      if ((*r)["error"].is_string()) h += ": " + html_escape((*r)["error"].get<std::string>());
      h += "</li>\n";
    }
    h += "</ul>\n";
  }

  h += "<table id=\"runs\"><thead><tr><th class=\"case\" rowspan=\"2\" data-col=\"0\">case</th>";
  const int per = 2 + static_cast<int>(std::size(kColumns));  // picture, run (status, time, report), metrics
  for (const std::string& x : methods)
    h += "<th class=\"group\" colspan=\"" + std::to_string(per) + "\">" + html_escape(x) + "</th>";
  h += "</tr><tr>";
  int col = 1;
  for (size_t k = 0; k < methods.size(); ++k) {
    h += "<th data-col=\"" + std::to_string(col++) + "\">picture</th>";
    h += "<th data-col=\"" + std::to_string(col++) + "\">run</th>";
    for (const Column& c : kColumns) h += "<th data-col=\"" + std::to_string(col++) + "\">" + html_escape(c.title) + "</th>";
  }
  h += "</tr></thead><tbody>\n";
  // Rows: cases with a run that is not done first, then in manifest order.
  std::vector<std::string> order = cases;
  auto worst = [&](const std::string& c) {
    int w = 3;
    for (const std::string& x : methods) w = std::min(w, status_rank((*cell[{c, x}])["status"]));
    return w;
  };
  std::stable_sort(order.begin(), order.end(), [&](const std::string& a, const std::string& b) { return worst(a) < worst(b); });
  for (const std::string& c : order) {
    h += "<tr><td class=\"case\" data-v=\"" + html_escape(c) + "\">" + html_escape(c) + "</td>";
    for (const std::string& x : methods) {
      const json& r = *cell[{c, x}];
      const std::string st = r["status"];
      if (r.contains("thumbnail") && r["thumbnail"].is_string()) {
        const std::string png = read_bytes(o.out / r["thumbnail"].get<std::string>());
        h += "<td class=\"thumb\" data-v=\"\"><img class=\"thumb\" alt=\"" + html_escape(c + " / " + x) +
             "\" src=\"data:image/png;base64," + base64_encode(png) + "\"></td>";
      } else {
        h += "<td class=\"thumb\" data-v=\"\"></td>";
      }
      // The run: status, time, report link; sorts by time (runs that are not done last).
      const bool timed = st == "done" && r["seconds"].is_number();
      h += "<td class=\"run " + st + "\" data-v=\"" + (timed ? fmt::format("{}", r["seconds"].get<double>()) : "") +
           "\" title=\"" + html_escape(r["error"].is_string() ? r["error"].get<std::string>() : "") + "\">" + st;
      if (timed) h += "<br>" + number(r["seconds"], 3) + " s";
      if (r.contains("report") && r["report"].is_string())
        h += "<br><a href=\"" + html_escape(r["report"].get<std::string>()) + "\">report</a>";
      h += "</td>";
      for (const Column& k : kColumns) {
        const json v = metric(r["metrics"], k.pointer);
        h += "<td data-v=\"" + (v.is_number() ? fmt::format("{}", v.get<double>()) : std::string()) + "\">" +
             number(v, k.digits) + "</td>";
      }
    }
    h += "</tr>\n";
  }
  h += "</tbody></table>\n";
  // Sorting: numbers numerically (empty last), text alphabetically; a second click reverses.
  h += "<script>\n"
       "document.querySelectorAll('#runs th[data-col]').forEach(th=>th.addEventListener('click',()=>{"
       "const col=+th.dataset.col,body=document.querySelector('#runs tbody'),rows=[...body.rows];"
       "const dir=th.dataset.dir==='1'?-1:1;th.dataset.dir=dir===1?'1':'-1';"
       "const key=r=>r.cells[col].dataset.v;"
       "rows.sort((a,b)=>{const x=key(a),y=key(b);if(x===''&&y==='')return 0;if(x==='')return 1;if(y==='')return -1;"
       "const p=parseFloat(x),q=parseFloat(y);return dir*(isNaN(p)||isNaN(q)?x.localeCompare(y):p-q);});"
       "rows.forEach(r=>body.appendChild(r));}));\n"
       "</script>\n</body></html>\n";
  return h;
}

json write_batch_summary(const BatchManifest& m, const BatchOptions& o) {
  const json s = collect_batch_summary(m, o);
  write_text_atomic(o.out / "summary.json", s.dump(1) + "\n");
  write_text_atomic(o.out / "summary.csv", batch_summary_csv(s));
  write_text_atomic(o.out / "summary.html", batch_summary_html(s, o));
  return s;
}

}  // namespace dragd3d::app
