#include "dragd3d/core/atomic_file.h"

#include <unistd.h>

#include <atomic>
#include <fstream>

#include "dragd3d/core/check.h"
#include "dragd3d/core/interrupt.h"

namespace dragd3d {

namespace fs = std::filesystem;

// Every temporary path is registered (core/interrupt.h), so a signal that ends the process
// removes it, until commit_temporary unregisters it.
fs::path temporary_path_for(const fs::path& path) {
  static std::atomic<int> counter{0};
  fs::path tmp = path;
  tmp += fmt::format(".tmp-{}-{}", ::getpid(), counter++);
  register_temporary(tmp);  // removed if a signal ends the process before commit_temporary
  return tmp;
}

void commit_temporary(const fs::path& tmp, const fs::path& path) {
  std::error_code ec;
  fs::rename(tmp, path, ec);
  const std::error_code rename_error = ec;
  if (ec) fs::remove(tmp, ec);
  unregister_temporary(tmp);
  if (rename_error) {
    ec = rename_error;
    throw IoError(fmt::format("{}: cannot write ({})", path.string(), ec.message()));
  }
}

void write_file_atomic(const fs::path& path, const std::function<void(std::ostream&)>& write,
                       bool binary) {
  const fs::path tmp = temporary_path_for(path);
  try {
    {
      std::ofstream out(tmp, binary ? std::ios::binary | std::ios::out : std::ios::out);
      DRAGD3D_CHECK_AS(IoError, out.good(), "{}: cannot write (folder missing or not writable)",
                       path.string());
      write(out);
      out.flush();
      DRAGD3D_CHECK_AS(IoError, out.good(), "{}: write failed (disk full?)", path.string());
    }
    commit_temporary(tmp, path);
  } catch (...) {
    std::error_code ec;
    fs::remove(tmp, ec);
    unregister_temporary(tmp);
    throw;
  }
}

void write_text_atomic(const fs::path& path, const std::string& contents) {
  write_file_atomic(path, [&](std::ostream& out) { out << contents; }, true);
}

void check_output_folder(const std::filesystem::path& out) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (fs::exists(out, ec)) {
    DRAGD3D_CHECK_AS(IoError, fs::is_directory(out, ec), "output = {}: exists and is not a folder", out.string());
    DRAGD3D_CHECK_AS(IoError, ::access(out.c_str(), W_OK | X_OK) == 0, "output = {}: folder is not writable",
                     out.string());
    return;
  }
  fs::path p = fs::absolute(out).parent_path();
  while (!p.empty() && !fs::exists(p, ec)) p = p.parent_path();
  DRAGD3D_CHECK_AS(IoError, !p.empty() && fs::is_directory(p, ec) && ::access(p.c_str(), W_OK | X_OK) == 0,
                   "output = {}: cannot create the folder ({} is not a writable folder)", out.string(), p.string());
}

}  // namespace dragd3d
