// `dragd3d model-info MODEL [--json]`: what a model is, read from configs and tensor headers only
// (no weights are loaded): family, widths, head counts, dtypes, parameters per component,
// prediction type, where the tokenizer comes from and, for a single file, what it ignores.
#include <cstdio>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>
#include <string>

#include "command.h"
#include "dragd3d/core/check.h"
#include "dragd3d/diffusion/model_dir.h"
#include "dragd3d/diffusion/safetensors.h"
#include "dragd3d/diffusion/single_file.h"
#include "model_options.h"

namespace dragd3d::app {
namespace {

namespace fs = std::filesystem;
using nlohmann::ordered_json;

/// A diffusers folder described the way a single file is: configs from its json files, parameter
/// counts and dtypes from the safetensors headers.
SingleFileInfo describe_folder(const fs::path& dir, const ModelOptions& options) {
  SingleFileInfo info;
  info.path = dir;
  info.format = "diffusers folder";
  info.unet = UNet2DConditionConfig::from_json_file(dir / "unet" / "config.json");
  info.vae = AutoencoderKLConfig::from_json_file(dir / "vae" / "config.json");
  info.text_encoder = CLIPTextConfig::from_json_file(dir / "text_encoder" / "config.json");
  info.scheduler = SchedulerConfig::from_json_file(dir / "scheduler" / "scheduler_config.json");
  if (!options.prediction.empty())
    info.scheduler.prediction_type = options.prediction == "epsilon" ? "epsilon" : "v_prediction";
  const bool sd2 = info.text_encoder.hidden_act == "gelu";
  info.text_layout = sd2 ? ldm::TextLayout::open_clip : ldm::TextLayout::clip;
  info.text_blocks_in_file = info.text_encoder.num_hidden_layers;
  const bool v = info.scheduler.prediction_type == "v_prediction";
  info.family = !sd2 ? "SD 1.x" : v ? "SD 2.x (768-v)" : "SD 2.x-base (512)";
  info.family_reason = fmt::format("text_encoder/config.json: hidden_act {}, {} wide", info.text_encoder.hidden_act,
                                   info.text_encoder.hidden_size);
  info.config_source = (dir / "*" / "config.json").string();
  info.prediction_source = options.prediction.empty() ? (dir / "scheduler" / "scheduler_config.json").string() : "--prediction";
  std::set<std::string> dtypes;
  const std::pair<const char*, const char*> files[] = {{"unet", "unet/diffusion_pytorch_model.safetensors"},
                                                       {"vae", "vae/diffusion_pytorch_model.safetensors"},
                                                       {"text_encoder", "text_encoder/model.safetensors"}};
  for (const auto& [name, file] : files) {
    const SafeTensorsFile f(dir / file);
    int64_t n = 0;
    for (const auto& k : f.keys()) {
      const auto& e = f.entry(k);
      if (e.dtype == "I64") continue;  // position_ids
      int64_t numel = 1;
      for (auto x : e.shape) numel *= x;
      n += numel;
      dtypes.insert(e.dtype);
    }
    info.parameters[name] = n;
  }
  info.dtypes.assign(dtypes.begin(), dtypes.end());
  const fs::path tok = options.tokenizer.empty() ? dir / "tokenizer" : options.tokenizer;
  info.tokenizer_dir = tok;
  info.tokenizer_source = options.tokenizer.empty() ? "the folder's tokenizer/" : "--tokenizer";
  return info;
}

std::vector<int64_t> unet_heads(const UNet2DConditionConfig& c) { return c.attention_head_dim; }

ordered_json to_json(const SingleFileInfo& i) {
  ordered_json j;
  j["model"] = i.path.string();
  j["format"] = i.format;
  j["family"] = i.family;
  j["family_reason"] = i.family_reason;
  j["config_source"] = i.config_source;
  j["dtypes"] = i.dtypes;
  const auto& u = i.unet;
  j["unet"] = {{"block_out_channels", u.block_out_channels},
               {"layers_per_block", u.layers_per_block},
               {"attention_heads", unet_heads(u)},
               {"down_block_types", u.down_block_types},
               {"transformer_layers_per_block", u.transformer_layers_per_block},
               {"cross_attention_dim", u.cross_attention_dim},
               {"use_linear_projection", u.use_linear_projection},
               {"in_channels", u.in_channels},
               {"out_channels", u.out_channels},
               {"norm_num_groups", u.norm_num_groups},
               {"sample_size", u.sample_size},
               {"parameters", i.parameters.count("unet") ? i.parameters.at("unet") : 0}};
  const auto& v = i.vae;
  j["vae"] = {{"block_out_channels", v.block_out_channels},
              {"layers_per_block", v.layers_per_block},
              {"latent_channels", v.latent_channels},
              {"norm_num_groups", v.norm_num_groups},
              {"scaling_factor", v.scaling_factor},
              {"parameters", i.parameters.count("vae") ? i.parameters.at("vae") : 0}};
  const auto& t = i.text_encoder;
  j["text_encoder"] = {{"layout", i.text_layout == ldm::TextLayout::clip ? "CLIP (SD 1.x)" : "OpenCLIP (SD 2.x)"},
                       {"hidden_size", t.hidden_size},
                       {"num_attention_heads", t.num_attention_heads},
                       {"num_hidden_layers", t.num_hidden_layers},
                       {"blocks_in_file", i.text_blocks_in_file},
                       {"intermediate_size", t.intermediate_size},
                       {"hidden_act", t.hidden_act},
                       {"vocab_size", t.vocab_size},
                       {"parameters", i.parameters.count("text_encoder") ? i.parameters.at("text_encoder") : 0}};
  j["prediction_type"] = i.scheduler.prediction_type;
  j["prediction_source"] = i.prediction_source;
  j["scheduler"] = {{"beta_schedule", i.scheduler.beta_schedule},
                    {"beta_start", i.scheduler.beta_start},
                    {"beta_end", i.scheduler.beta_end},
                    {"num_train_timesteps", i.scheduler.num_train_timesteps},
                    {"steps_offset", i.scheduler.steps_offset}};
  j["tokenizer"] = {{"dir", i.tokenizer_dir.string()}, {"source", i.tokenizer_source}};
  j["ignored"] = i.ignored;
  j["ignored_tensors"] = i.ignored_tensors;
  return j;
}

std::string millions(int64_t n) { return fmt::format("{:.1f}M", static_cast<double>(n) / 1e6); }

void print_text(const SingleFileInfo& i) {
  auto row = [](const char* name, const std::string& value) { std::printf("%-12s %s\n", name, value.c_str()); };
  row("model", fmt::format("{} ({}, {})", i.path.string(), i.format, fmt::join(i.dtypes, "+")));
  row("family", fmt::format("{} ({})", i.family, i.family_reason));
  row("configs", i.config_source);
  const auto& u = i.unet;
  row("unet", fmt::format("widths [{}], {} layers per block, heads [{}], cross-attention {}, {} projections, "
                          "in/out {}/{} channels, {} groups, {} parameters",
                          fmt::join(u.block_out_channels, ", "), u.layers_per_block, fmt::join(unet_heads(u), ", "),
                          u.cross_attention_dim, u.use_linear_projection ? "linear" : "1x1-conv", u.in_channels,
                          u.out_channels, u.norm_num_groups, millions(i.parameters.count("unet") ? i.parameters.at("unet") : 0)));
  const auto& v = i.vae;
  row("vae", fmt::format("widths [{}], {} layers per block, {} latent channels, scaling {}, {} parameters",
                         fmt::join(v.block_out_channels, ", "), v.layers_per_block, v.latent_channels, v.scaling_factor,
                         millions(i.parameters.count("vae") ? i.parameters.at("vae") : 0)));
  const auto& t = i.text_encoder;
  row("text", fmt::format("{}, width {}, {} heads, runs {} of {} blocks, ffn {}, {}, vocab {}, {} parameters",
                          i.text_layout == ldm::TextLayout::clip ? "CLIP" : "OpenCLIP", t.hidden_size,
                          t.num_attention_heads, t.num_hidden_layers, i.text_blocks_in_file, t.intermediate_size,
                          t.hidden_act, t.vocab_size,
                          millions(i.parameters.count("text_encoder") ? i.parameters.at("text_encoder") : 0)));
  row("prediction", fmt::format("{} (from {})", i.scheduler.prediction_type, i.prediction_source));
  row("scheduler", fmt::format("{} {}..{}, {} steps, steps_offset {}", i.scheduler.beta_schedule, i.scheduler.beta_start,
                               i.scheduler.beta_end, i.scheduler.num_train_timesteps, i.scheduler.steps_offset));
  row("tokenizer", i.tokenizer_dir.empty() ? i.tokenizer_source
                                           : fmt::format("{} ({})", i.tokenizer_dir.string(), i.tokenizer_source));
  if (i.ignored.empty()) row("ignored", "nothing");
  for (size_t k = 0; k < i.ignored.size(); ++k) row(k == 0 ? "ignored" : "", i.ignored[k]);
}

const Registrar register_model_info(65, [](CLI::App& parent) {
  struct Args {
    std::string model;
    bool json = false;
    ModelOptions options;
  };
  auto args = std::make_shared<Args>();
  CLI::App* sub = parent.add_subcommand(
      "model-info", "What a model is (a diffusers folder or a single-file checkpoint): family, widths, heads, dtype, "
                    "parameters, prediction type, tokenizer, what is ignored; reads no weights");
  sub->add_option("model", args->model, "Diffusers folder, single-file checkpoint, or Hugging Face id in the local cache")
      ->required();
  sub->add_flag("--json", args->json, "Print one JSON object instead of the table");
  add_model_options(sub, args->options);
  return std::make_pair(sub, Action([args]() {
    std::error_code ec;
    SingleFileInfo info;
    if (fs::is_regular_file(args->model, ec)) {
      info = SingleFileCheckpoint::open(args->model, args->options)->info();
    } else {
      const auto dir = resolve_model_dir(args->model);
      DRAGD3D_CHECK_AS(ModelLoadError, args->options.model_config.empty(),
                       "--model-config {}: only for a single-file checkpoint; {} is a diffusers folder",
                       args->options.model_config.string(), dir.string());
      info = describe_folder(dir, args->options);
    }
    if (args->json) std::printf("%s\n", to_json(info).dump(1).c_str());
    else print_text(info);
    std::fflush(stdout);
    return 0;
  }));
});

}  // namespace
}  // namespace dragd3d::app
