// CLIP tokenizer against the golden token ids of transformers (no-ftfy path), and unit checks of
// the text cleaning.
#include "dragd3d/diffusion/clip_tokenizer.h"

#include <gtest/gtest.h>

#include "dragd3d/diffusion/model_check.h"
#include "support/fixtures.h"

namespace dragd3d {
namespace {

namespace fs = std::filesystem;

fs::path golden() { return test::golden_sd_dir(); }

void expect_all_pass(const std::vector<CheckResult>& results, size_t expected_count) {
  EXPECT_EQ(results.size(), expected_count);
  for (const auto& r : results) EXPECT_TRUE(r.passed()) << r.name << ": " << r.rel_error << " mismatching prompts";
}

TEST(CLIPTokenizer, CleanTextNoFtfy) {
  EXPECT_EQ(CLIPTokenizer::clean_text("   Leading\tand  TRAILING \n"), "leading and trailing");
  EXPECT_EQ(CLIPTokenizer::clean_text("a\xE2\x80\x8B" "b"), "ab");                   // U+200B removed
  EXPECT_EQ(CLIPTokenizer::clean_text("a\xC2\xA0" "b"), "a b");                      // NBSP is whitespace
  EXPECT_EQ(CLIPTokenizer::clean_text("e\xCC\x81"), "\xC3\xA9");                     // NFC: e + U+0301 -> é
  EXPECT_EQ(CLIPTokenizer::clean_text("\xC3\x85NGSTR\xC3\x96M"), "\xC3\xA5ngstr\xC3\xB6m");  // Å Ö lowercased
  EXPECT_EQ(CLIPTokenizer::clean_text("\xE6\x97\xA5\xE6\x9C\xAC"), "\xE6\x97\xA5 \xE6\x9C\xAC");  // CJK split
  EXPECT_EQ(CLIPTokenizer::clean_text("\xD0\x9F\xD1\x80"), "\xD0\xBF\xD1\x80");     // Cyrillic П -> п
}

TEST(CLIPTokenizer, TinyVocabBothConventionsSd2Dir) {
  DRAGD3D_REQUIRE_DATA(golden(), "golden/sd");
  expect_all_pass(check_tokenizer_case(golden() / "models/tiny-sd2", golden() / "cases/tokenizer_tiny.json"), 8);
}

TEST(CLIPTokenizer, TinyVocabPadConventionFromConfig) {
  DRAGD3D_REQUIRE_DATA(golden(), "golden/sd");
  CLIPTokenizer sd2(golden() / "models/tiny-sd2/tokenizer");
  CLIPTokenizer sd15(golden() / "models/tiny-sd15/tokenizer");
  EXPECT_EQ(sd2.pad_id(), 0);
  EXPECT_EQ(sd15.pad_id(), 609);
  EXPECT_EQ(sd2.bos_id(), 608);
  EXPECT_EQ(sd2.eos_id(), 609);
  // SD2's pad "!" is a special token: every "!" in a prompt becomes id 0.
  EXPECT_EQ(sd2.encode("an armchair!"), (std::vector<int64_t>{608, 526, 538, 0, 609}));
  EXPECT_EQ(sd15.encode("an armchair!"), (std::vector<int64_t>{608, 526, 538, 256, 609}));
  auto ids = sd15.encode_padded("a cat");
  ASSERT_EQ(ids.size(), 77u);
  EXPECT_EQ(ids[76], 609);
  EXPECT_EQ(sd15.encode_batch({"", "a"}).sizes(), (std::vector<int64_t>{2, 77}));
}

TEST(CLIPTokenizer, RealVocabBothConventions) {
  DRAGD3D_REQUIRE_DATA(golden(), "golden/sd");
  expect_all_pass(check_tokenizer_case(golden() / "tokenizer-clip-real", golden() / "cases/tokenizer_real.safetensors"), 8);
}

TEST(CLIPTokenizer, TruncatesTo77) {
  DRAGD3D_REQUIRE_DATA(golden(), "golden/sd");
  CLIPTokenizer tok(golden() / "tokenizer-clip-real");
  std::string many;
  for (int i = 0; i < 100; ++i) many += "a ";
  auto ids = tok.encode_padded(many);
  ASSERT_EQ(ids.size(), 77u);
  EXPECT_EQ(ids.front(), 49406);
  EXPECT_EQ(ids[75], 320);
  EXPECT_EQ(ids.back(), 49407);
}

}  // namespace
}  // namespace dragd3d
