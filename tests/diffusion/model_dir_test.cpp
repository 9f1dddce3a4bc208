// Model discovery: folders and Hugging Face cache entries built by the test (no network).
#include "dragd3d/diffusion/model_dir.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>

#include "dragd3d/core/error.h"
#include "support/fixtures.h"

namespace dragd3d {
namespace {

namespace fs = std::filesystem;

/// Sets an environment variable for the test's scope.
struct ScopedEnv {
  ScopedEnv(const char* name, const std::string& value) : name_(name) {
    if (const char* old = std::getenv(name)) old_ = old, had_ = true;
    ::setenv(name, value.c_str(), 1);
  }
  ~ScopedEnv() {
    if (had_) ::setenv(name_, old_.c_str(), 1);
    else ::unsetenv(name_);
  }
  const char* name_;
  std::string old_;
  bool had_ = false;
};

fs::path make_cache_entry(const fs::path& cache, const std::string& folder, const std::string& commit, bool ref = true) {
  const auto snap = cache / folder / "snapshots" / commit;
  fs::create_directories(snap / "unet");
  std::ofstream(snap / "model_index.json") << "{}";
  if (ref) {
    fs::create_directories(cache / folder / "refs");
    std::ofstream(cache / folder / "refs" / "main") << commit;  // no newline, as huggingface_hub writes it
  }
  return snap;
}

TEST(ModelDir, FolderIsReturnedAsIs) {
  auto dir = test::temp_dir("modeldir-folder");
  EXPECT_EQ(resolve_model_dir(dir.string()), dir);
}

TEST(ModelDir, ResolvesHubIdThroughRefsMain) {
  auto cache = test::temp_dir("modeldir-cache");
  const auto snap = make_cache_entry(cache, "models--stabilityai--stable-diffusion-2-1-base", "5ede9e4bf3e3fd1cb0ef2f7a3fff13ee514fdf06");
  make_cache_entry(cache, "models--stabilityai--stable-diffusion-2-1-base", "0000000000000000000000000000000000000000", false);
  ScopedEnv env("HF_HUB_CACHE", cache.string());
  EXPECT_EQ(resolve_model_dir("stabilityai/stable-diffusion-2-1-base"), snap);
  EXPECT_EQ(resolve_model_dir("stabilityai/stable-diffusion-2-1-base@0000000000000000000000000000000000000000"),
            cache / "models--stabilityai--stable-diffusion-2-1-base/snapshots/0000000000000000000000000000000000000000");
}

TEST(ModelDir, HfHomeAndSearchOrder) {
  auto home = test::temp_dir("modeldir-hfhome");
  const auto snap = make_cache_entry(home / "hub", "models--org--name", "abc");
  ScopedEnv unset_cache("HF_HUB_CACHE", (home / "empty").string());
  ScopedEnv env("HF_HOME", home.string());
  const auto dirs = hf_hub_cache_dirs();
  ASSERT_GE(dirs.size(), 2u);
  EXPECT_EQ(dirs[0], home / "empty");
  EXPECT_EQ(resolve_model_dir("org/name"), snap);
}

TEST(ModelDir, IdNotInCacheSaysWhereItLooked) {
  auto cache = test::temp_dir("modeldir-miss");
  ScopedEnv env("HF_HUB_CACHE", cache.string());
  try {
    resolve_model_dir("nobody/no-such-model");
    FAIL() << "expected ModelLoadError";
  } catch (const ModelLoadError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("nobody/no-such-model"), std::string::npos) << msg;
    EXPECT_NE(msg.find((cache / "models--nobody--no-such-model").string()), std::string::npos) << msg;
    EXPECT_NE(msg.find("never downloads"), std::string::npos) << msg;
    EXPECT_NE(msg.find("--model"), std::string::npos) << msg;
    EXPECT_EQ(msg.find('\n'), std::string::npos);
  }
  EXPECT_THROW(resolve_model_dir("/no/such/folder"), ModelLoadError);
}

}  // namespace
}  // namespace dragd3d
