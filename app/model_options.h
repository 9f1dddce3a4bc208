// The options that say what a single-file checkpoint lacks (diffusion/single_file.h), shared by
// every subcommand that takes --model.
#pragma once

#include <CLI/CLI.hpp>

#include "dragd3d/diffusion/single_file.h"

namespace dragd3d::app {

inline void add_model_options(CLI::App* sub, ModelOptions& o) {
  sub->add_option("--model-config", o.model_config,
                  "For a single-file --model: a folder with diffusers config files (unet/, vae/, text_encoder/, "
                  "scheduler/; any SD diffusers folder) replacing the built-in presets");
  sub->add_option("--tokenizer", o.tokenizer,
                  "Tokenizer folder (an SD diffusers folder's tokenizer/, or CLIP's vocab.json + merges.txt); for a "
                  "single file the default is a tokenizer/ folder beside it");
  sub->add_option("--prediction", o.prediction, "Override the prediction type: epsilon or v")
      ->check(CLI::IsMember({"epsilon", "v", "v_prediction"}));
}

}  // namespace dragd3d::app
