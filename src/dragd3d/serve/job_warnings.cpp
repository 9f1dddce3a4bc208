#include "dragd3d/serve/job_warnings.h"

#include <spdlog/sinks/base_sink.h>
#include <spdlog/spdlog.h>

#include <mutex>

namespace dragd3d::serve {

namespace {

thread_local WarningCapture* t_capture = nullptr;
thread_local std::function<void(const std::string&)>* t_handler = nullptr;

// Forwards warnings to the capture of the thread that logs them; the other sinks print as before.
class CaptureSink final : public spdlog::sinks::base_sink<spdlog::details::null_mutex> {
 protected:
  void sink_it_(const spdlog::details::log_msg& msg) override {
    if (msg.level < spdlog::level::warn || !t_handler) return;
    std::string text(msg.payload.data(), msg.payload.size());
    if (const auto nl = text.find('\n'); nl != std::string::npos) text.resize(nl);
    (*t_handler)(text);
  }
  void flush_() override {}
};

void install_sink_once() {
  // Installed when the first capture starts (before the first job's thread logs anything), so
  // the logger's sink list does not change while another thread logs.
  static std::once_flag once;
  std::call_once(once, [] { spdlog::default_logger()->sinks().push_back(std::make_shared<CaptureSink>()); });
}

}  // namespace

WarningCapture::WarningCapture(std::function<void(const std::string&)> on_warning)
    : on_warning_(std::move(on_warning)), outer_(t_capture) {
  install_sink_once();
  t_capture = this;
  t_handler = &on_warning_;
}

WarningCapture::~WarningCapture() {
  t_capture = outer_;
  t_handler = outer_ ? &outer_->on_warning_ : nullptr;
}

}  // namespace dragd3d::serve
