// Ref: transformers/models/clip/tokenization_clip.py (CLIPTokenizer, the slow tokenizer, 4.33)
// The CLIP byte-level BPE tokenizer as the Stable Diffusion pipelines call it, on the "no ftfy"
// text-cleaning path (transformers' BasicTokenizer: control/format characters removed,
// whitespace normalised, spaces around CJK ideographs, NFC, lowercase). Special-token text in a
// prompt (`<|startoftext|>`, `<|endoftext|>` and the pad token, e.g. SD2's "!") is recognised as
// that special token, as the slow tokenizer does.
#pragma once

#include <ATen/core/Tensor.h>
#include <cstdint>
#include <filesystem>
#include <string>
#include <unordered_map>
#include <vector>

namespace dragd3d {

class CLIPTokenizer {
 public:
  /// Loads `dir`/vocab.json, merges.txt and tokenizer_config.json (special_tokens_map.json as a
  /// fallback for the special tokens). \throw ModelLoadError naming the file and field.
  explicit CLIPTokenizer(const std::filesystem::path& dir);

  /// The BPE tokens of `text` (tokenize() of transformers: no BOS/EOS, untruncated).
  std::vector<std::string> tokenize(const std::string& text) const;
  /// BOS + ids + EOS, untruncated (tokenizer(text).input_ids).
  std::vector<int64_t> encode(const std::string& text) const;
  /// tokenizer(text, padding="max_length", max_length, truncation=True).input_ids: BOS, the first
  /// max_length − 2 ids, EOS, then pad ids up to `max_length` (default model_max_length).
  std::vector<int64_t> encode_padded(const std::string& text, int64_t max_length = -1) const;
  /// encode_padded of each text as an int64 tensor [N, max_length].
  at::Tensor encode_batch(const std::vector<std::string>& texts, int64_t max_length = -1) const;

  /// transformers' BasicTokenizer(do_lower_case, strip_accents=False, do_split_on_punc=False):
  /// the no-ftfy cleaning, returning the cleaned words joined by single spaces (UTF-8).
  static std::string clean_text(const std::string& text);

  int64_t bos_id() const { return bos_id_; }
  int64_t eos_id() const { return eos_id_; }
  int64_t pad_id() const { return pad_id_; }
  int64_t unk_id() const { return unk_id_; }
  int64_t model_max_length() const { return model_max_length_; }
  const std::string& pad_token() const { return pad_token_; }
  int64_t token_to_id(const std::string& token) const;  ///< unk id when absent
  /// Replaces the pad token (e.g. "!" for SD2's convention, "<|endoftext|>" for SD1's); it becomes
  /// a special token, so its text in a prompt maps to the pad id.
  void set_pad_token(const std::string& token);

 private:
  std::vector<std::string> bpe(const std::string& word) const;  // byte-mapped word → BPE symbols
  std::vector<std::string> split_special(const std::string& text) const;

  std::unordered_map<std::string, int64_t> vocab_;
  std::unordered_map<std::string, int> merge_ranks_;  // "a b" → rank
  std::string bos_token_, eos_token_, pad_token_, unk_token_;
  std::vector<std::string> special_tokens_;  // longest first
  int64_t bos_id_ = 0, eos_id_ = 0, pad_id_ = 0, unk_id_ = 0, model_max_length_ = 77;
};

}  // namespace dragd3d
