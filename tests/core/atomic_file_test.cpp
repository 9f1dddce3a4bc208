// Atomic writes: the destination appears whole or not at all; a failed write leaves nothing.
#include "dragd3d/core/atomic_file.h"

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

#include "dragd3d/core/error.h"
#include "support/fixtures.h"

namespace dragd3d {
namespace {

namespace fs = std::filesystem;

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

size_t entries(const fs::path& dir) { return static_cast<size_t>(std::distance(fs::directory_iterator(dir), {})); }

TEST(AtomicFile, WritesAndReplaces) {
  const fs::path dir = test::temp_dir("atomic");
  write_text_atomic(dir / "a.txt", "first");
  write_text_atomic(dir / "a.txt", "second");
  EXPECT_EQ(slurp(dir / "a.txt"), "second");
  EXPECT_EQ(entries(dir), 1u);
}

TEST(AtomicFile, FailureLeavesNothingAndKeepsTheOldFile) {
  const fs::path dir = test::temp_dir("atomic-fail");
  write_text_atomic(dir / "a.txt", "old");
  EXPECT_THROW(write_file_atomic(dir / "a.txt",
                                 [](std::ostream& out) {
                                   out << "partial";
                                   throw InvalidInput("boom");
                                 }),
               InvalidInput);
  EXPECT_EQ(slurp(dir / "a.txt"), "old");
  EXPECT_EQ(entries(dir), 1u);
}

TEST(AtomicFile, MissingFolderIsAnIoErrorNamingThePath) {
  const fs::path target = test::temp_dir("atomic-missing") / "no" / "such" / "x.txt";
  try {
    write_text_atomic(target, "x");
    FAIL() << "no throw";
  } catch (const IoError& e) {
    EXPECT_NE(std::string(e.what()).find(target.string()), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace dragd3d
