// model-check for tokenizer_{tiny,real}.{json,safetensors}: token strings and ids, exact, for
// both pad conventions on the no-ftfy path (the ftfy variants are not implemented).
#include <fstream>
#include <nlohmann/json.hpp>
#include <torch/torch.h>

#include "dragd3d/core/check.h"
#include "dragd3d/diffusion/clip_tokenizer.h"
#include "dragd3d/diffusion/model_check.h"
#include "dragd3d/diffusion/model_source.h"

namespace dragd3d {

std::vector<CheckResult> check_tokenizer_case(const ModelSource& model,
                                              const std::filesystem::path& case_file) {
  auto json_path = case_file;
  json_path.replace_extension(".json");
  auto st_path = case_file;
  st_path.replace_extension(".safetensors");
  std::ifstream is(json_path);
  if (!is) throw IoError(fmt::format("{}: cannot open (the tokenizer case's JSON half)", json_path.string()));
  nlohmann::json doc;
  try {
    doc = nlohmann::json::parse(is);
  } catch (const nlohmann::json::exception& e) {
    throw IoError(fmt::format("{}: invalid JSON ({})", json_path.string(), e.what()));
  }
  CLIPTokenizer tok = model.tokenizer();
  const auto prompts = doc.at("prompts").get<std::vector<std::string>>();
  std::unique_ptr<SafeTensorsFile> st;
  if (std::filesystem::exists(st_path)) st = std::make_unique<SafeTensorsFile>(st_path);

  std::vector<CheckResult> results;
  for (const auto& [convention, pad, prefix] :
       {std::tuple{"sd2_pad_!", "!", "sd2"}, std::tuple{"sd15_pad_eos", "<|endoftext|>", "sd15"}}) {
    tok.set_pad_token(pad);
    const auto& rows = doc.at(convention).at("noftfy");
    DRAGD3D_CHECK(rows.size() == prompts.size(), "{}: {}.noftfy has {} rows for {} prompts", json_path.string(),
                  convention, rows.size(), prompts.size());
    CheckResult tokens{std::string(prefix) + ".noftfy.tokens", 0, 0};
    CheckResult unpadded{std::string(prefix) + ".noftfy.ids_unpadded_untruncated", 0, 0};
    CheckResult pipeline{std::string(prefix) + ".noftfy.ids_pipeline", 0, 0};
    for (size_t i = 0; i < prompts.size(); ++i) {
      if (tok.tokenize(prompts[i]) != rows[i].at("tokens").get<std::vector<std::string>>()) tokens.rel_error += 1;
      if (tok.encode(prompts[i]) != rows[i].at("ids_unpadded_untruncated").get<std::vector<int64_t>>())
        unpadded.rel_error += 1;
      if (tok.encode_padded(prompts[i], 77) != rows[i].at("ids_pipeline").get<std::vector<int64_t>>())
        pipeline.rel_error += 1;
    }
    results.push_back(tokens);
    results.push_back(unpadded);
    results.push_back(pipeline);
    const std::string key = std::string(prefix) + ".noftfy.input_ids";
    if (st && st->contains(key)) {
      CheckResult r{key, relative_error(tok.encode_batch(prompts, 77), st->tensor(key)), 0};
      results.push_back(r);
    }
  }
  return results;
}

std::vector<CheckResult> check_tokenizer_case(const std::filesystem::path& model_dir,
                                              const std::filesystem::path& case_file) {
  return check_tokenizer_case(ModelSource::open(model_dir.string()), case_file);
}

}  // namespace dragd3d
