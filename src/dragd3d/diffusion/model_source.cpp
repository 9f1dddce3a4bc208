// ModelSource (see model_source.h): one place that tells a folder from a single file.
#include "dragd3d/diffusion/model_source.h"

#include "dragd3d/core/check.h"
#include "dragd3d/diffusion/model_dir.h"

namespace dragd3d {

namespace fs = std::filesystem;

ModelSource ModelSource::open(const std::string& model, const ModelOptions& options) {
  ModelSource s;
  s.options_ = options;
  if (!options.prediction.empty() && options.prediction != "epsilon" && options.prediction != "v" &&
      options.prediction != "v_prediction")
    throw InvalidInput(fmt::format("--prediction '{}': expected epsilon or v", options.prediction));
  std::error_code ec;
  if (!model.empty() && fs::is_regular_file(model, ec)) {
    s.path_ = model;
    s.single_ = SingleFileCheckpoint::open(s.path_, options);
    return s;
  }
  s.path_ = resolve_model_dir(model);
  if (fs::is_regular_file(s.path_, ec)) {  // a cached repository of single files (model_dir.h)
    s.single_ = SingleFileCheckpoint::open(s.path_, options);
    return s;
  }
  if (!options.model_config.empty())
    throw InvalidInput(fmt::format("--model-config {}: only for a single-file checkpoint; {} is a diffusers folder, "
                                   "which has its own config files",
                                   options.model_config.string(), s.path_.string()));
  return s;
}

fs::path ModelSource::tokenizer_dir() const {
  if (single_) return single_->info().tokenizer_dir;
  if (!options_.tokenizer.empty()) {
    if (fs::exists(options_.tokenizer / "tokenizer" / "vocab.json")) return options_.tokenizer / "tokenizer";
    return options_.tokenizer;
  }
  return fs::exists(path_ / "tokenizer" / "vocab.json") ? path_ / "tokenizer" : path_;
}

CLIPTokenizer ModelSource::tokenizer() const {
  if (single_) return single_->tokenizer();
  return CLIPTokenizer(tokenizer_dir());
}

CLIPTextModel ModelSource::text_encoder() const {
  return single_ ? single_->text_encoder() : CLIPTextModel::from_pretrained(path_ / "text_encoder");
}

UNet2DConditionModel ModelSource::unet() const {
  return single_ ? single_->unet() : UNet2DConditionModel::from_pretrained(path_ / "unet");
}

AutoencoderKL ModelSource::vae() const {
  return single_ ? single_->vae() : AutoencoderKL::from_pretrained(path_ / "vae");
}

SchedulerConfig ModelSource::scheduler_config() const {
  if (single_) return single_->info().scheduler;
  auto c = SchedulerConfig::from_json_file(path_ / "scheduler" / "scheduler_config.json");
  if (!options_.prediction.empty()) c.prediction_type = options_.prediction == "epsilon" ? "epsilon" : "v_prediction";
  return c;
}

}  // namespace dragd3d
