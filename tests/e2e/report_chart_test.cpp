// report.html's loss charts on crafted series: a log axis spans the positive values only; values
// that are 0 (or rounding residues like 1e-31) sit on the lower edge with a note naming their
// iterations; series with negative values, or whose positive values span less than two decades,
// stay linear without a note.
#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "dragd3d/job/report.h"

namespace dragd3d {
namespace {

using json = nlohmann::json;

std::string chart_of(const std::vector<double>& boundary) {
  ReportData d;
  d.name = "zeros";
  d.prior = "none";
  for (size_t i = 0; i < boundary.size(); ++i) d.iterations.push_back({{"iteration", i}, {"boundary", boundary[i]}});
  return report_html(d);
}

// The y-axis tick labels of the page's (single) chart.
std::vector<std::string> y_ticks(const std::string& html) {
  std::vector<std::string> ticks;
  const std::regex re("class=\"ytick\">([^<]*)<");
  for (auto it = std::sregex_iterator(html.begin(), html.end(), re); it != std::sregex_iterator(); ++it)
    ticks.push_back((*it)[1].str());
  return ticks;
}

// The largest y coordinate of the polyline (the lower edge of the plot is at y = 174).
double max_polyline_y(const std::string& html) {
  const std::regex re("<polyline class=\"series\" points=\"([^\"]*)\"");
  std::smatch m;
  EXPECT_TRUE(std::regex_search(html, m, re));
  std::istringstream in(m[1].str());
  double ymax = 0;
  for (std::string pt; in >> pt;) ymax = std::max(ymax, std::stod(pt.substr(pt.find(',') + 1)));
  return ymax;
}

TEST(ReportChart, LogAxisSpansThePositiveValuesAndNamesTheZeros) {
  // As the elephant example's L_bd: exactly 0 first, then residues of 1e-31, then 0.1 → 1e-4,
  // with one more exact 0 at iteration 50.
  std::vector<double> y(100);
  for (size_t i = 0; i < y.size(); ++i) y[i] = i < 10 ? 0.0 : i < 20 ? 1e-31 : 0.1 * std::pow(1e-3, (i - 20) / 79.0);
  y[50] = 0;
  const std::string html = chart_of(y);
  EXPECT_NE(html.find("iteration (log y)"), std::string::npos);
  const std::vector<std::string> ticks = y_ticks(html);
  EXPECT_EQ(ticks, (std::vector<std::string>{"0.0001", "0.001", "0.01", "0.1"}));
  EXPECT_NE(html.find("0 at iterations 0–19, 50 (on the lower edge)"), std::string::npos) << html;
  EXPECT_NEAR(max_polyline_y(html), 174.0, 1e-9);  // the zeros on the lower edge, nothing below
  EXPECT_EQ(log_axis_zero_level(y), 0.1 * kReportZeroRelative);
}

TEST(ReportChart, ResiduesAloneAreZerosToo) {
  std::vector<double> y(40);
  for (size_t i = 0; i < y.size(); ++i) y[i] = i % 10 == 3 ? 1e-30 : 1.0 / static_cast<double>(1 + i * i);
  const std::string html = chart_of(y);
  EXPECT_EQ(y_ticks(html).front(), "0.0001");  // the smallest positive value, 1/1522
  EXPECT_NE(html.find("0 at iterations 3, 13, 23, 33 (on the lower edge)"), std::string::npos);
}

TEST(ReportChart, ManyZeroRunsAreCounted) {
  std::vector<double> y(60);
  for (size_t i = 0; i < y.size(); ++i) y[i] = i % 10 < 2 ? 0.0 : std::pow(10.0, -static_cast<double>(i) / 10);
  const std::string html = chart_of(y);
  EXPECT_NE(html.find("0 at iterations 0–1, 10–11, 20–21, 30–31 and 2 more (on the lower edge)"), std::string::npos);
}

TEST(ReportChart, LinearAxesHaveNoZeroNote) {
  // Zeros among values of one decade: linear (0 is on the axis).
  std::string html = chart_of({0.0, 0.5, 1.0, 0.0, 0.7});
  EXPECT_EQ(html.find("(log y)"), std::string::npos);
  EXPECT_EQ(html.find("0 at iterations"), std::string::npos);
  EXPECT_EQ(y_ticks(html).front(), "0");
  // A negative value: linear, whatever the span.
  html = chart_of({-1.0, 0.0, 1e-6, 10.0});
  EXPECT_EQ(html.find("(log y)"), std::string::npos);
  EXPECT_EQ(html.find("0 at iterations"), std::string::npos);
  // Positive throughout and four decades: log, no note.
  html = chart_of({10.0, 1.0, 0.1, 0.01, 0.001});
  EXPECT_NE(html.find("(log y)"), std::string::npos);
  EXPECT_EQ(html.find("0 at iterations"), std::string::npos);
  EXPECT_EQ(log_axis_zero_level({0.0, 0.0}), -1);
}

}  // namespace
}  // namespace dragd3d
