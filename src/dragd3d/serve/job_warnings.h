// The warnings a job logs, for the page (issue 29, point 2): the library logs them through
// spdlog (core/log.h), where the CLI prints them; the server's jobs run on their own threads, so
// one extra sink on the default logger hands each warning logged on a thread to the capture that
// thread holds, and a job keeps them in its status.
#pragma once

#include <functional>
#include <string>

namespace dragd3d::serve {

/// While it lives, every warning (or error) logged on the constructing thread is passed to
/// `on_warning` (its text, one line), besides going to the usual sinks. Captures nest: the
/// innermost one gets them.
class WarningCapture {
 public:
  explicit WarningCapture(std::function<void(const std::string&)> on_warning);
  ~WarningCapture();
  WarningCapture(const WarningCapture&) = delete;
  WarningCapture& operator=(const WarningCapture&) = delete;

 private:
  std::function<void(const std::string&)> on_warning_;
  WarningCapture* outer_;
};

}  // namespace dragd3d::serve
