#include "dragd3d/serve/json_body.h"

#include "dragd3d/core/check.h"
#include "dragd3d/core/error.h"

namespace dragd3d::serve {

using nlohmann::json;

namespace {

// A SAX pass that builds nothing and stops at the first container past the limit.
struct DepthCheck : nlohmann::json_sax<json> {
  int depth = 0;
  bool too_deep = false;

  bool open() {
    too_deep = ++depth > kMaxJsonDepth;
    return !too_deep;
  }
  bool null() override { return true; }
  bool boolean(bool) override { return true; }
  bool number_integer(number_integer_t) override { return true; }
  bool number_unsigned(number_unsigned_t) override { return true; }
  bool number_float(number_float_t, const string_t&) override { return true; }
  bool string(string_t&) override { return true; }
  bool binary(binary_t&) override { return true; }
  bool start_object(std::size_t) override { return open(); }
  bool key(string_t&) override { return true; }
  bool end_object() override { return --depth, true; }
  bool start_array(std::size_t) override { return open(); }
  bool end_array() override { return --depth, true; }
  bool parse_error(std::size_t, const std::string&, const nlohmann::detail::exception&) override { return false; }
};

}  // namespace

json parse_json_bounded(std::string_view text, const std::string& what) {
  DepthCheck check;
  json::sax_parse(text.begin(), text.end(), &check, json::input_format_t::json, /*strict=*/true);
  if (check.too_deep) throw InvalidInput(fmt::format("{}: nesting deeper than {} levels (the limit)", what, kMaxJsonDepth));
  try {
    return json::parse(text.begin(), text.end());
  } catch (const json::parse_error& e) {
    const std::string m = e.what();
    const auto pos = m.find("syntax error");
    throw InvalidInput(fmt::format("{}: not valid JSON ({})", what, pos == std::string::npos ? m : m.substr(pos)));
  }
}

}  // namespace dragd3d::serve
