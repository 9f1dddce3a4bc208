// Where tests find their data, and the skip rule when it is absent.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

namespace dragd3d::test {

/// ../shared beside the checkout (cases/ and golden/), or empty when absent.
std::filesystem::path shared_dir();
/// ../shared/golden/sd (the tiny Stable Diffusion models and their cases), or empty when absent.
std::filesystem::path golden_sd_dir();
/// The CGAL demo meshes the setup extracts (data/cgal/meshes), or empty when absent.
std::filesystem::path cgal_mesh_dir();
/// The dragd3d executable under test.
std::filesystem::path dragd3d_binary();
/// The repository root.
std::filesystem::path source_dir();
/// A fresh empty folder under the system temp folder, unique to this test.
std::filesystem::path temp_dir(const std::string& name);
/// Removes every folder temp_dir() made in this process and returns how many there were. The test
/// main calls it after a run in which every test passed (unless DRAGD3D_KEEP_TEST_DIRS is set); a
/// failed run keeps them for inspection.
size_t remove_temp_dirs();

/// The CGAL meshes used by property tests: single-component manifold meshes with >= 500 faces.
std::vector<std::string> cgal_property_meshes();

struct CommandResult {
  int exit_code = 0;
  std::string out;  ///< stdout and stderr together
};
/// Runs a shell command line and captures its output and exit code.
CommandResult run_command(const std::string& command_line);

}  // namespace dragd3d::test

/// Skips the current test with a clear message when `path` is empty or missing.
#define DRAGD3D_REQUIRE_DATA(path, what)                                                  \
  do {                                                                                    \
    if ((path).empty() || !std::filesystem::exists(path))                                 \
      GTEST_SKIP() << "skipped: " << (what) << " not found at '" << (path).string()       \
                   << "' (../shared beside the checkout, or data/ from scripts/setup.sh)"; \
  } while (false)
