// Tests of the safetensors reader on files the tests write themselves (valid and corrupt).
#include "dragd3d/diffusion/safetensors.h"

#include <gtest/gtest.h>

#include <fstream>
#include <torch/torch.h>

#include "dragd3d/core/error.h"
#include "support/fixtures.h"

namespace dragd3d {
namespace {

namespace fs = std::filesystem;

/// A raw safetensors file: the given header JSON text, then `data_bytes` zero bytes.
fs::path write_raw(const fs::path& dir, const std::string& name, const std::string& header, size_t data_bytes,
                   int64_t header_len_override = -1) {
  fs::path p = dir / name;
  std::ofstream os(p, std::ios::binary);
  uint64_t n = header_len_override >= 0 ? static_cast<uint64_t>(header_len_override) : header.size();
  for (int i = 0; i < 8; ++i) os.put(static_cast<char>((n >> (8 * i)) & 0xff));
  os << header;
  std::string zeros(data_bytes, '\0');
  os << zeros;
  return p;
}

std::string load_error(const fs::path& p) {
  try {
    SafeTensorsFile f(p);
    for (const auto& k : f.keys()) f.tensor(k);
  } catch (const ModelLoadError& e) {
    return e.what();
  }
  return "";
}

TEST(SafeTensors, RoundTripsAllDtypesAndMetadata) {
  auto dir = test::temp_dir("st-roundtrip");
  auto a = torch::randn({3, 4});
  auto b = torch::arange(77, torch::kInt64).reshape({1, 77});
  auto c = torch::randn({5}).to(torch::kFloat16);
  auto d = torch::randn({2, 2}).to(torch::kBFloat16);
  write_safetensors(dir / "x.safetensors", {{"zeta", a}, {"alpha", b}, {"c", c}, {"d", d}}, {{"format", "pt"}});
  SafeTensorsFile f(dir / "x.safetensors");
  ASSERT_EQ(f.keys(), (std::vector<std::string>{"zeta", "alpha", "c", "d"}));  // file (data) order
  EXPECT_EQ(f.metadata().at("format"), "pt");
  EXPECT_TRUE(torch::equal(f.tensor("zeta"), a));
  EXPECT_TRUE(torch::equal(f.tensor("alpha"), b));
  EXPECT_TRUE(torch::equal(f.tensor("c"), c));
  EXPECT_TRUE(torch::equal(f.tensor("d"), d));
  EXPECT_EQ(f.entry("alpha").dtype, "I64");
  EXPECT_EQ(f.entry("zeta").shape, (std::vector<int64_t>{3, 4}));
  EXPECT_FALSE(f.contains("nope"));
  EXPECT_THROW(f.tensor("nope"), ModelLoadError);
}

TEST(SafeTensors, ReadsGoldenCaseFile) {
  auto shared = test::shared_dir();
  DRAGD3D_REQUIRE_DATA(shared, "../shared (golden/sd)");
  SafeTensorsFile f(shared / "golden/sd/cases/text_encoder_tiny-sd2.safetensors");
  EXPECT_TRUE(f.metadata().count("case_info"));
  auto ids = f.tensor("input_ids");
  EXPECT_EQ(ids.scalar_type(), torch::kInt64);
  EXPECT_EQ(ids.sizes(), (std::vector<int64_t>{4, 77}));
  EXPECT_EQ(ids[1][0].item<int64_t>(), 608);  // BOS of the tiny vocab
}

TEST(SafeTensors, TruncatedFileNamesFileAndTensor) {
  auto dir = test::temp_dir("st-trunc");
  write_safetensors(dir / "ok.safetensors", {{"w", torch::randn({16, 16})}});
  std::ifstream is(dir / "ok.safetensors", std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(is)), {});
  std::ofstream(dir / "cut.safetensors", std::ios::binary) << bytes.substr(0, bytes.size() - 100);
  auto msg = load_error(dir / "cut.safetensors");
  EXPECT_NE(msg.find("cut.safetensors"), std::string::npos) << msg;
  EXPECT_NE(msg.find("'w'"), std::string::npos) << msg;
  EXPECT_NE(msg.find("past the end"), std::string::npos) << msg;
  std::ofstream(dir / "tiny.safetensors", std::ios::binary) << bytes.substr(0, 5);
  EXPECT_NE(load_error(dir / "tiny.safetensors").find("truncated"), std::string::npos);
  std::ofstream(dir / "hdr.safetensors", std::ios::binary) << bytes.substr(0, 20);
  EXPECT_NE(load_error(dir / "hdr.safetensors").find("truncated"), std::string::npos);
}

TEST(SafeTensors, HeaderValidation) {
  auto dir = test::temp_dir("st-header");
  auto past = write_raw(dir, "past.safetensors",
                        R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},"b":{"dtype":"F32","shape":[2],"data_offsets":[8,16]}})",
                        12);
  auto msg = load_error(past);
  EXPECT_NE(msg.find("past.safetensors"), std::string::npos) << msg;
  EXPECT_NE(msg.find("'b'"), std::string::npos) << msg;

  auto overlap = write_raw(dir, "overlap.safetensors",
                           R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},"b":{"dtype":"F32","shape":[2],"data_offsets":[4,12]}})",
                           16);
  EXPECT_NE(load_error(overlap).find("overlap"), std::string::npos);

  auto size = write_raw(dir, "size.safetensors", R"({"a":{"dtype":"F32","shape":[3],"data_offsets":[0,8]}})", 8);
  msg = load_error(size);
  EXPECT_NE(msg.find("'a'"), std::string::npos) << msg;
  EXPECT_NE(msg.find("needs 12"), std::string::npos) << msg;

  auto dtype = write_raw(dir, "dtype.safetensors", R"({"a":{"dtype":"F8_E9","shape":[2],"data_offsets":[0,2]}})", 2);
  msg = load_error(dtype);
  EXPECT_NE(msg.find("unknown dtype 'F8_E9'"), std::string::npos) << msg;
  EXPECT_NE(msg.find("dtype.safetensors"), std::string::npos) << msg;

  auto insane = write_raw(dir, "insane.safetensors", "{}", 0, int64_t(1) << 40);
  EXPECT_NE(load_error(insane).find("not sane"), std::string::npos);

  auto json = write_raw(dir, "json.safetensors", R"({"a":{"dtype":)", 0);
  EXPECT_NE(load_error(json).find("not valid JSON"), std::string::npos);

  EXPECT_NE(load_error(dir / "absent.safetensors").find("cannot open"), std::string::npos);
}

}  // namespace
}  // namespace dragd3d
