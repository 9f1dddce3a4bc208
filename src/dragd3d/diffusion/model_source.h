// Where a Stable Diffusion model is: a diffusers folder (or a Hugging Face id resolved in the
// local cache, model_dir.h), or a single-file checkpoint (single_file.h) with what it lacks from
// ModelOptions. Every loader (txt2img, model-check, the edit's prior) gets its networks here.
#pragma once

#include <filesystem>
#include <memory>
#include <string>

#include "dragd3d/diffusion/single_file.h"

namespace dragd3d {

class ModelSource {
 public:
  /// `model`: an existing file is a single-file checkpoint, an existing folder a diffusers folder,
  /// anything else an id ORG/NAME[@REV] looked up in the local hub cache. A folder is only listed
  /// here (components load when asked); a single file is opened and settled (single_file.h).
  /// `options.model_config` applies to single files only; `tokenizer` and `prediction` to both.
  /// \throw ModelLoadError / InvalidInput in one line.
  static ModelSource open(const std::string& model, const ModelOptions& options = {});

  const std::filesystem::path& path() const { return path_; }
  /// The single file's checkpoint, or null for a diffusers folder.
  const SingleFileCheckpoint* single_file() const { return single_.get(); }

  CLIPTokenizer tokenizer() const;
  /// The folder tokenizer() reads (for a folder: its tokenizer/, or the folder itself when it is
  /// a bare tokenizer folder).
  std::filesystem::path tokenizer_dir() const;
  CLIPTextModel text_encoder() const;
  UNet2DConditionModel unet() const;
  AutoencoderKL vae() const;
  SchedulerConfig scheduler_config() const;

 private:
  std::filesystem::path path_;
  ModelOptions options_;
  std::shared_ptr<const SingleFileCheckpoint> single_;
};

}  // namespace dragd3d
