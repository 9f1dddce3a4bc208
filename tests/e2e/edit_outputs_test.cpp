// What `dragd3d edit` writes for the user to look at (app/edit_outputs.h, app/report.h): preview
// sheets on their schedule, the frame sequence and the MP4 through ffmpeg (a fake one on PATH
// that records its arguments; none on PATH; one that fails), before_after.png, and report.html
// (self-contained, escaped, one curve per loss series, the stage table) — through the binary on a
// small generated sphere, and the report page itself on crafted log lines (decimation, log scale,
// stage means and shares).
#include <gtest/gtest.h>
#include <spdlog/fmt/fmt.h>
#include <sys/stat.h>

#include <algorithm>

#include <fstream>
#include <nlohmann/json.hpp>
#include <regex>
#include <sstream>

#include "dragd3d/render/image_io.h"
#include "dragd3d/job/report.h"
#include "edit_cli_util.h"
#include "support/fixtures.h"
#include "support/mesh_gen.h"

namespace dragd3d {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using test::edit;
using test::quote;
using test::read_log;
using test::read_text;

std::vector<fs::path> files_in(const fs::path& dir) {
  std::vector<fs::path> out;
  if (!fs::exists(dir)) return out;
  for (const auto& e : fs::directory_iterator(dir)) out.push_back(e.path());
  std::sort(out.begin(), out.end());
  return out;
}

size_t count(const std::string& s, const std::string& needle) {
  size_t n = 0;
  for (size_t p = s.find(needle); p != std::string::npos; p = s.find(needle, p + needle.size())) ++n;
  return n;
}

// The point counts of every loss curve in the page.
std::vector<size_t> polyline_sizes(const std::string& html) {
  std::vector<size_t> sizes;
  const std::regex re("<polyline class=\"series\" points=\"([^\"]*)\"");
  for (auto it = std::sregex_iterator(html.begin(), html.end(), re); it != std::sregex_iterator(); ++it) {
    std::istringstream in((*it)[1].str());
    size_t n = 0;
    for (std::string pt; in >> pt;) ++n;
    sizes.push_back(n);
  }
  return sizes;
}

const std::string kPrompt = R"(a <b>ball</b> & "friends")";
const std::string kPromptEscaped = "a &lt;b&gt;ball&lt;/b&gt; &amp; &quot;friends&quot;";

class EditOutputs : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = test::temp_dir(std::string("edit-outputs-") +
                          ::testing::UnitTest::GetInstance()->current_test_info()->name());
    Eigen::MatrixXd V;
    Eigen::MatrixXi F;
    test::sphere_mesh(2, V, F);  // 128 faces
    std::ofstream off(dir_ / "ball.off");
    off << "OFF\n" << V.rows() << " " << F.rows() << " 0\n";
    for (Eigen::Index i = 0; i < V.rows(); ++i) off << V(i, 0) << " " << V(i, 1) << " " << V(i, 2) << "\n";
    for (Eigen::Index i = 0; i < F.rows(); ++i) off << "3 " << F(i, 0) << " " << F(i, 1) << " " << F(i, 2) << "\n";
    Eigen::Index top = 0;
    V.col(0).maxCoeff(&top);
    const json spec = {{"mesh", "ball.off"},
                       {"prompt", kPrompt},
                       {"prior", "none"},
                       {"handles", {{{"vertex", top}, {"offset", {0.0, 0.0, 0.3}}}}},
                       {"region", {{"sphere", {{"center", {V(top, 0), V(top, 1), V(top, 2)}}, {"radius", 1.0}}}}},
                       {"rigid", {{"sphere", {{"center", {0.0, 1.0, 0.0}}, {"radius", 0.5}}}}}};
    std::ofstream(dir_ / "ball.json") << spec.dump(1);
    fs::create_directories(dir_ / "bin");
    fs::create_directories(dir_ / "empty-bin");
  }
  // A fake ffmpeg that records its arguments, one a line, and writes its last argument (the
  // output file); `exit_code` != 0: writes nothing and fails.
  void fake_ffmpeg(int exit_code = 0) {
    const fs::path script = dir_ / "bin" / "ffmpeg";
    std::ofstream(script) << "#!/bin/sh\nfor a in \"$@\"; do printf '%s\\n' \"$a\"; done > " << quote(dir_ / "ffmpeg.args")
                          << "\n"
                          << (exit_code == 0 ? "for last; do :; done; printf 'not really a video' > \"$last\"\n"
                                             : "echo 'Unknown encoder libx264' >&2\n")
                          << "exit " << exit_code << "\n";
    ::chmod(script.c_str(), 0755);
  }
  test::CommandResult edit(const std::string& args, const fs::path& path_dir) {
    return test::run_command("PATH=" + quote(path_dir) + " " + quote(test::dragd3d_binary()) + " edit " +
                             quote(dir_ / "ball.json") + " " + args);
  }
  fs::path dir_;
};

TEST_F(EditOutputs, PreviewsFramesVideoAndReport) {
  fake_ffmpeg();
  const fs::path out = dir_ / "out";
  const auto r = edit("--iterations 30 --preview-every 10 --frame-every 10 --out " + quote(out), dir_ / "bin");
  ASSERT_EQ(r.exit_code, 0) << r.out;

  // Previews: iterations 10, 20, 30; four 256² views in a row with 4-pixel gaps.
  const std::vector<fs::path> previews = files_in(out / "previews");
  ASSERT_EQ(previews.size(), 3u) << r.out;
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(previews[k].filename(), fmt::format("iter_{:06d}.png", 10 * (k + 1)));
    const Image img = read_png(previews[k]);
    EXPECT_EQ(img.width, 4 * 256 + 5 * 4);
    EXPECT_EQ(img.height, 256 + 2 * 4);
  }
  EXPECT_EQ(read_text(out / "preview.png"), read_text(previews.back()));
  EXPECT_NE(read_text(previews.front()), read_text(previews.back()));  // the mesh moved

  // Frames: the rest state and iterations 10, 20, 30, numbered consecutively, 2×2 sheets (even sides).
  const std::vector<fs::path> frames = files_in(out / "frames");
  ASSERT_EQ(frames.size(), 4u);
  for (int k = 0; k < 4; ++k) {
    EXPECT_EQ(frames[k].filename(), fmt::format("frame_{:06d}.png", k));
    const Image img = read_png(frames[k]);
    EXPECT_EQ(img.width, 2 * 256 + 3 * 4);
    EXPECT_EQ(img.height, 2 * 256 + 3 * 4);
  }

  // The video through ffmpeg, written under a temporary name and renamed.
  EXPECT_EQ(read_text(out / "edit.mp4"), "not really a video");
  const std::string args = read_text(dir_ / "ffmpeg.args");
  for (const std::string& a : {(out / "frames" / "frame_%06d.png").string(), std::string("libx264"),
                               std::string("yuv420p"), std::string("-frames:v\n4\n"), std::string("-nostdin")})
    EXPECT_NE(args.find(a), std::string::npos) << a << " not in:\n" << args;
  for (const fs::path& p : files_in(out)) EXPECT_EQ(p.filename().string().find(".tmp-"), std::string::npos) << p;

  // before_after.png: the input's four 384² views on the top row, the result's below.
  const Image ba = read_png(out / "before_after.png");
  EXPECT_EQ(ba.width, 4 * 384 + 5 * 4);
  EXPECT_EQ(ba.height, 2 * 384 + 3 * 4);
  EXPECT_TRUE(fs::exists(out / "before.png") && fs::exists(out / "after.png"));

  // report.html: self-contained, escaped, one 30-point curve per series, both images embedded.
  const std::string html = read_text(out / "report.html");
  EXPECT_EQ(html.rfind("<!DOCTYPE html>", 0), 0u);
  EXPECT_NE(html.find("<title>dragd3d edit: ball.json</title>"), std::string::npos);
  EXPECT_NE(html.find("class=\"status done\""), std::string::npos);
  EXPECT_NE(html.find(kPromptEscaped), std::string::npos);
  EXPECT_EQ(html.find("<b>ball"), std::string::npos);
  EXPECT_EQ(html.find("http"), std::string::npos);  // no external URL of any kind
  EXPECT_NE(html.find(fs::absolute(dir_ / "ball.off").lexically_normal().string()), std::string::npos);
  EXPECT_EQ(count(html, "<svg"), 6u);
  EXPECT_EQ(polyline_sizes(html), std::vector<size_t>(6, 30));
  EXPECT_EQ(count(html, "data:image/png;base64,"), 2u);
  EXPECT_NE(html.find("data:image/png;base64," + base64_encode(read_text(out / "before_after.png")) + "\""),
            std::string::npos);
  EXPECT_NE(html.find("data:image/png;base64," + base64_encode(read_text(out / "preview.png")) + "\""),
            std::string::npos);
  // The resolved specification, escaped, in a <pre>.
  EXPECT_NE(html.find("&quot;preview_every&quot;: 10"), std::string::npos);
  // The stage table exactly when the log has per-stage timings.
  bool stages = false;
  std::ifstream log(out / "log.jsonl");
  for (std::string line; std::getline(log, line);) stages |= json::parse(line).contains("stages");
  EXPECT_EQ(html.find("<table class=\"stages\">") != std::string::npos, stages);
  EXPECT_NE(html.find("preview / frame image (mean of 4,"), std::string::npos);  // frame 0, then 3 shared renders
}

TEST_F(EditOutputs, RealFfmpegMakesAnH264Mp4) {
  const auto which = test::run_command("command -v ffmpeg");
  if (which.exit_code != 0) GTEST_SKIP() << "skipped: ffmpeg is not on PATH";
  const fs::path ffmpeg_dir = fs::path(which.out.substr(0, which.out.find('\n'))).parent_path();
  const fs::path out = dir_ / "out";
  const auto r = edit("--iterations 6 --preview-every 0 --frame-every 2 --quiet --out " + quote(out), ffmpeg_dir);
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const std::string mp4 = read_text(out / "edit.mp4");
  ASSERT_GT(mp4.size(), 1000u) << r.out;
  EXPECT_EQ(mp4.substr(4, 4), "ftyp");                 // an ISO media file
  EXPECT_NE(mp4.find("avc1"), std::string::npos);      // H.264
  for (const fs::path& p : files_in(out)) EXPECT_EQ(p.filename().string().find(".tmp-"), std::string::npos) << p;
}

TEST_F(EditOutputs, NoFfmpegOnPathKeepsFramesAndSaysHow) {
  const fs::path out = dir_ / "out";
  const auto r = edit("--iterations 12 --preview-every 0 --frame-every 5 --out " + quote(out), dir_ / "empty-bin");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_FALSE(fs::exists(out / "edit.mp4"));
  EXPECT_EQ(files_in(out / "frames").size(), 4u);  // rest, 5, 10 and the final state (12)
  EXPECT_NE(r.out.find("ffmpeg is not on PATH"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("frame_%06d.png"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(out / "previews"));
  EXPECT_FALSE(fs::exists(out / "preview.png"));
}

TEST_F(EditOutputs, FailingFfmpegIsAWarning) {
  fake_ffmpeg(1);
  const fs::path out = dir_ / "out";
  const auto r = edit("--iterations 10 --frame-every 5 --no-report --out " + quote(out), dir_ / "bin");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("edit.mp4 not written"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("Unknown encoder libx264"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(out / "edit.mp4"));
  for (const fs::path& p : files_in(out)) EXPECT_EQ(p.filename().string().find(".tmp-"), std::string::npos) << p;
  EXPECT_EQ(files_in(out / "frames").size(), 3u);
  EXPECT_TRUE(fs::exists(out / "before_after.png"));
  EXPECT_FALSE(fs::exists(out / "report.html"));  // --no-report
}

TEST_F(EditOutputs, NoRendersNoImagesButAReport) {
  fake_ffmpeg();
  const fs::path out = dir_ / "out";
  const auto r = edit("--iterations 10 --preview-every 2 --frame-every 2 --no-renders --out " + quote(out), dir_ / "bin");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  for (const char* f : {"previews", "frames", "preview.png", "before.png", "after.png", "before_after.png", "edit.mp4"})
    EXPECT_FALSE(fs::exists(out / f)) << f;
  const std::string html = read_text(out / "report.html");
  EXPECT_EQ(html.find("data:image/png"), std::string::npos);
  EXPECT_EQ(polyline_sizes(html), std::vector<size_t>(6, 10));
}

TEST_F(EditOutputs, RerunReplacesStalePreviews) {
  const fs::path out = dir_ / "out";
  const auto r = edit("--iterations 20 --preview-every 4 --frame-every 4 --quiet --out " + quote(out), dir_ / "empty-bin");
  ASSERT_EQ(r.exit_code, 0);
  EXPECT_EQ(r.out, "");  // --quiet: not even the ffmpeg hint
  EXPECT_EQ(files_in(out / "previews").size(), 5u);
  EXPECT_EQ(files_in(out / "frames").size(), 6u);
  ASSERT_EQ(edit("--iterations 20 --preview-every 10 --frame-every 10 --quiet --out " + quote(out), dir_ / "empty-bin")
                .exit_code,
            0);
  EXPECT_EQ(files_in(out / "previews").size(), 2u);
  EXPECT_EQ(files_in(out / "frames").size(), 3u);
}

TEST_F(EditOutputs, InterruptedRunWritesAnInterruptedReport) {
  const fs::path out = dir_ / "out";
  const std::string cmd = quote(test::dragd3d_binary()) + " edit " + quote(dir_ / "ball.json") +
                          " --iterations 100000000 --preview-every 1000 --quiet --out " + quote(out);
  // As in edit_test.cpp: signal once the loop runs (the log's temporary exists).
  const std::string wait_running = "for i in $(seq 600); do ls " + quote(out) +
                                   "/log.jsonl.tmp-* >/dev/null 2>&1 && break; sleep 0.1; done; sleep 0.5";
  const auto r = test::run_command("(timeout 300 " + cmd + " & pid=$!; " + wait_running +
                                   "; kill -INT $pid; wait $pid; echo exit=$?)");
  EXPECT_NE(r.out.find("exit=130"), std::string::npos) << r.out;
  const std::string html = read_text(out / "report.html");
  EXPECT_NE(html.find("class=\"status interrupted\""), std::string::npos);
  // A preview of the state it stopped in, even off the schedule.
  EXPECT_TRUE(fs::exists(out / "preview.png"));
  EXPECT_EQ(count(html, "data:image/png;base64,"), 2u);
}

// ---- the report page on crafted data ---------------------------------------------------------

TEST(EditReport, Base64AndEscaping) {
  EXPECT_EQ(base64_encode(""), "");
  EXPECT_EQ(base64_encode("f"), "Zg==");
  EXPECT_EQ(base64_encode("fo"), "Zm8=");
  EXPECT_EQ(base64_encode("foo"), "Zm9v");
  EXPECT_EQ(base64_encode("foob"), "Zm9vYg==");
  EXPECT_EQ(base64_encode("fooba"), "Zm9vYmE=");
  EXPECT_EQ(base64_encode("foobar"), "Zm9vYmFy");
  EXPECT_EQ(base64_encode(std::string("\xff\x00\xfe", 3)), "/wD+");
  EXPECT_EQ(html_escape(R"(<a href="x">'&'</a>)"), "&lt;a href=&quot;x&quot;&gt;&#39;&amp;&#39;&lt;/a&gt;");
}

TEST(EditReport, DecimationKeepsEndsAndSpikes) {
  std::vector<double> v(3000, 1.0);
  v[1234] = 50;   // a spike
  v[2222] = -7;   // a dip
  v[100] = std::nan("");
  const std::vector<size_t> keep = decimate_series(v);
  // A constant stretch gives one point per bucket (its minimum is its maximum).
  EXPECT_LE(keep.size(), static_cast<size_t>(kReportMaxPoints));
  EXPECT_GE(keep.size(), 250u);
  EXPECT_EQ(keep.front(), 0u);
  EXPECT_EQ(keep.back(), 2999u);
  EXPECT_TRUE(std::is_sorted(keep.begin(), keep.end()));
  EXPECT_TRUE(std::adjacent_find(keep.begin(), keep.end()) == keep.end());
  EXPECT_NE(std::find(keep.begin(), keep.end(), 1234u), keep.end());
  EXPECT_NE(std::find(keep.begin(), keep.end(), 2222u), keep.end());
  EXPECT_EQ(std::find(keep.begin(), keep.end(), 100u), keep.end());
  EXPECT_EQ(decimate_series(std::vector<double>(37, 2.0)).size(), 37u);
}

TEST(EditReport, LongRunWithStages) {
  ReportData d;
  d.name = "chair<1>.json";
  d.prior = "dds";
  d.status = "interrupted";
  const int n = 2400;
  for (int i = 0; i < n; ++i) {
    json l = {{"iteration", i},
              {"loss", 10.0 * std::pow(1e-4, i / double(n))},  // four decades: a log axis
              {"user", 1.0},
              {"reg", 0.5},
              {"boundary", 0.0},
              {"prior", 2.0 - i / double(n)},
              {"max_handle_error_pct", 5.0},
              {"ms", i == 0 ? 5000.0 : 100.0}};
    l["stages"] = {{"render", i == 0 ? 4000.0 : 10.0}, {"poisson", 5.0}, {"custom", 1.0}};
    if (i % 2 == 0) l["stages"]["unet"] = 60.0;  // on half of the iterations
    d.iterations.push_back(l);
  }
  d.summary = {{"loss", 0.001}, {"flipped_faces", 0}, {"iterations_done", n}, {"partial", true}};
  d.resolved_spec = {{"prompt", "a chair"}, {"iterations", 5000}, {"mesh", "/data/chair.obj"}, {"model", "m<x>"}};
  d.wall_seconds = 250;
  d.images = {{"before and after", "/nonexistent/before_after.png"}};
  const std::string html = report_html(d);

  EXPECT_NE(html.find("dragd3d edit: chair&lt;1&gt;.json"), std::string::npos);
  EXPECT_NE(html.find("class=\"status interrupted\""), std::string::npos);
  EXPECT_NE(html.find("m&lt;x&gt;"), std::string::npos);
  EXPECT_NE(html.find("2400 of 5000"), std::string::npos);
  EXPECT_NE(html.find("before and after: not available"), std::string::npos);
  // Six series (max_handle_error_pct included), each decimated to at most 500 points.
  const std::vector<size_t> sizes = polyline_sizes(html);
  ASSERT_EQ(sizes.size(), 6u);
  EXPECT_EQ(sizes[0], 500u);  // strictly decreasing: each bucket's minimum and maximum differ
  EXPECT_EQ(sizes[4], 500u);
  for (size_t s : sizes) {
    EXPECT_LE(s, 500u);
    EXPECT_GE(s, 250u);  // constant series: one point per bucket
  }
  // The total loss spans four decades: log axis with decade ticks; the others are linear.
  EXPECT_EQ(count(html, "iteration (log y)"), 1u);
  for (const char* tick : {">0.001<", ">0.01<", ">0.1<", ">1<", ">10<"}) EXPECT_NE(html.find(tick), std::string::npos) << tick;
  // Stage means over iterations 1.. (the first is warm-up), shares of the iteration time.
  EXPECT_NE(html.find("<tr><td>render</td><td>10.000</td><td>10.0%</td><td>2399</td></tr>"), std::string::npos);
  EXPECT_NE(html.find("<tr><td>unet</td><td>60.000</td><td>30.0%</td><td>1199</td></tr>"), std::string::npos);
  EXPECT_NE(html.find("<tr><td>poisson</td><td>5.000</td><td>5.0%</td><td>2399</td></tr>"), std::string::npos);
  EXPECT_NE(html.find("<tr><td>custom</td><td>1.000</td><td>1.0%</td><td>2399</td></tr>"), std::string::npos);
  // Canonical order first (render, unet, poisson), unknown keys after.
  EXPECT_LT(html.find("<td>render</td>"), html.find("<td>unet</td>"));
  EXPECT_LT(html.find("<td>unet</td>"), html.find("<td>poisson</td>"));
  EXPECT_LT(html.find("<td>poisson</td>"), html.find("<td>custom</td>"));
  // other = 100 − 10 − 5 − 1 − 60·1199/2399 (unet on half of the iterations) = 54.0125 ms per iteration.
  EXPECT_NE(html.find("<tr><td>other</td><td>54.013</td><td>54.0%</td>"), std::string::npos);
  EXPECT_NE(html.find("100.000 ms"), std::string::npos);
  EXPECT_LT(html.size(), 200000u);
}

TEST(EditReport, NoStagesNoTable) {
  ReportData d;
  d.name = "x";
  d.prior = "none";
  for (int i = 0; i < 3; ++i) d.iterations.push_back({{"iteration", i}, {"loss", 1.0}, {"ms", 2.0}});
  const std::string html = report_html(d);
  EXPECT_EQ(html.find("<table class=\"stages\">"), std::string::npos);
  EXPECT_NE(html.find("No per-stage timings"), std::string::npos);
  EXPECT_EQ(polyline_sizes(html), std::vector<size_t>{3});  // a constant series still draws
  EXPECT_NE(html.find("(none)"), std::string::npos);         // empty prompt
}

}  // namespace
}  // namespace dragd3d
