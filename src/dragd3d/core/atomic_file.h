// Writing output files without ever leaving a partial one: write to a temporary name in the
// same folder, then rename over the destination. Inputs are never overwritten.
#pragma once

#include <filesystem>
#include <functional>
#include <iosfwd>
#include <string>

namespace dragd3d {

/// Calls `write(stream)` on a temporary file next to `path`, flushes, then renames it to `path`.
/// On any exception the temporary file is removed and the exception propagates.
/// \throw IoError when the folder is not writable or the write fails.
void write_file_atomic(const std::filesystem::path& path,
                       const std::function<void(std::ostream&)>& write, bool binary = true);

/// Writes `contents` to `path` atomically (see write_file_atomic).
void write_text_atomic(const std::filesystem::path& path, const std::string& contents);

/// A temporary path next to `path` (same folder, so rename is atomic), unique per process.
std::filesystem::path temporary_path_for(const std::filesystem::path& path);

/// Renames `tmp` to `path`, removing `tmp` on failure. \throw IoError on failure.
void commit_temporary(const std::filesystem::path& tmp, const std::filesystem::path& path);

/// Checks, before any work is done, that `out` is a writable folder or can be created.
/// \throw IoError naming the folder ("output = DIR: ...") otherwise.
void check_output_folder(const std::filesystem::path& out);

}  // namespace dragd3d
