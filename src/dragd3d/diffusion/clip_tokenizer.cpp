// Ref: transformers/models/clip/tokenization_clip.py, transformers/models/bert/tokenization_bert.py
// (BasicTokenizer), transformers/tokenization_utils.py (special-token splitting).
#include "dragd3d/diffusion/clip_tokenizer.h"

#include <algorithm>
#include <array>
#include <limits>
#include <fstream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <sstream>
#include <torch/torch.h>

#include "dragd3d/core/check.h"
#include "dragd3d/diffusion/clip_unicode_data.h"

namespace dragd3d {
namespace {

namespace fs = std::filesystem;
using u32string = std::u32string;

// ---- UTF-8 ------------------------------------------------------------------------------------

u32string utf8_decode(const std::string& s) {
  u32string out;
  out.reserve(s.size());
  size_t i = 0;
  while (i < s.size()) {
    const auto c = static_cast<unsigned char>(s[i]);
    int len = c < 0x80 ? 1 : (c >> 5) == 0x6 ? 2 : (c >> 4) == 0xE ? 3 : (c >> 3) == 0x1E ? 4 : 0;
    char32_t cp = len == 1 ? c : len == 2 ? (c & 0x1F) : len == 3 ? (c & 0x0F) : (c & 0x07);
    bool ok = len > 0 && i + static_cast<size_t>(len) <= s.size();
    for (int k = 1; ok && k < len; ++k) {
      const auto cc = static_cast<unsigned char>(s[i + static_cast<size_t>(k)]);
      if ((cc >> 6) != 0x2) ok = false;
      cp = (cp << 6) | (cc & 0x3F);
    }
    if (!ok) {
      out.push_back(0xFFFD);  // invalid byte: replaced, then removed by the cleaner as Python would
      i += 1;
      continue;
    }
    out.push_back(cp);
    i += static_cast<size_t>(len);
  }
  return out;
}

void utf8_append(std::string& out, char32_t cp) {
  if (cp < 0x80) {
    out.push_back(static_cast<char>(cp));
  } else if (cp < 0x800) {
    out.push_back(static_cast<char>(0xC0 | (cp >> 6)));
    out.push_back(static_cast<char>(0x80 | (cp & 0x3F)));
  } else if (cp < 0x10000) {
    out.push_back(static_cast<char>(0xE0 | (cp >> 12)));
    out.push_back(static_cast<char>(0x80 | ((cp >> 6) & 0x3F)));
    out.push_back(static_cast<char>(0x80 | (cp & 0x3F)));
  } else {
    out.push_back(static_cast<char>(0xF0 | (cp >> 18)));
    out.push_back(static_cast<char>(0x80 | ((cp >> 12) & 0x3F)));
    out.push_back(static_cast<char>(0x80 | ((cp >> 6) & 0x3F)));
    out.push_back(static_cast<char>(0x80 | (cp & 0x3F)));
  }
}

std::string utf8_encode(const u32string& s) {
  std::string out;
  for (char32_t c : s) utf8_append(out, c);
  return out;
}

// ---- Unicode facts (clip_unicode_data.h) -------------------------------------------------------

enum CharClass : uint32_t { kRemoved = 0, kSpace = 1, kLetter = 2, kNumber = 3, kOther = 4 };

CharClass char_class(char32_t cp) {
  const auto& runs = clip_unicode::kClassRuns;
  const auto* end = std::end(runs);
  const auto* it = std::upper_bound(std::begin(runs), end, static_cast<uint32_t>(cp),
                                    [](uint32_t v, const uint32_t(&r)[2]) { return v < r[0]; });
  return static_cast<CharClass>((*(it - 1))[1]);
}

template <size_t N>
const uint32_t* find_row(const uint32_t (&table)[][N], size_t size, uint32_t cp) {
  size_t lo = 0, hi = size;
  while (lo < hi) {
    size_t mid = (lo + hi) / 2;
    if (table[mid][0] < cp) lo = mid + 1; else hi = mid;
  }
  return lo < size && table[lo][0] == cp ? table[lo] : nullptr;
}

#define DRAGD3D_TABLE(t) clip_unicode::t, std::size(clip_unicode::t)

uint32_t combining_class(char32_t cp) {
  const uint32_t* r = find_row<2>(DRAGD3D_TABLE(kCombiningClass), cp);
  return r ? r[1] : 0;
}

// Hangul syllable constants (Unicode ch. 3.12).
constexpr char32_t kSBase = 0xAC00, kLBase = 0x1100, kVBase = 0x1161, kTBase = 0x11A7;
constexpr char32_t kLCount = 19, kVCount = 21, kTCount = 28, kNCount = kVCount * kTCount, kSCount = kLCount * kNCount;

void decompose(char32_t cp, u32string& out) {
  if (cp >= kSBase && cp < kSBase + kSCount) {
    const char32_t s = cp - kSBase;
    out.push_back(kLBase + s / kNCount);
    out.push_back(kVBase + (s % kNCount) / kTCount);
    if (s % kTCount != 0) out.push_back(kTBase + s % kTCount);
    return;
  }
  const uint32_t* r = find_row<3>(DRAGD3D_TABLE(kDecomposition), cp);
  if (r == nullptr) {
    out.push_back(cp);
    return;
  }
  decompose(r[1], out);
  if (r[2] != 0) decompose(r[2], out);
}

char32_t compose_pair(char32_t a, char32_t b) {
  if (a >= kLBase && a < kLBase + kLCount && b >= kVBase && b < kVBase + kVCount)
    return kSBase + ((a - kLBase) * kVCount + (b - kVBase)) * kTCount;
  if (a >= kSBase && a < kSBase + kSCount && (a - kSBase) % kTCount == 0 && b > kTBase && b < kTBase + kTCount)
    return a + (b - kTBase);
  const auto& t = clip_unicode::kComposition;
  const auto* it = std::lower_bound(std::begin(t), std::end(t), std::pair<uint32_t, uint32_t>(a, b),
                                    [](const uint32_t(&r)[3], const std::pair<uint32_t, uint32_t>& k) {
                                      return r[0] != k.first ? r[0] < k.first : r[1] < k.second;
                                    });
  return it != std::end(t) && (*it)[0] == a && (*it)[1] == b ? (*it)[2] : 0;
}

/// unicodedata.normalize("NFC", s): canonical decomposition, canonical ordering, composition.
u32string nfc(const u32string& s) {
  u32string d;
  for (char32_t c : s) decompose(c, d);
  for (size_t i = 1; i < d.size(); ++i) {  // stable insertion sort of each run of non-starters
    const uint32_t cc = combining_class(d[i]);
    if (cc == 0) continue;
    size_t j = i;
    while (j > 0 && combining_class(d[j - 1]) > cc) {
      std::swap(d[j - 1], d[j]);
      --j;
    }
  }
  if (d.empty()) return d;
  u32string out;
  size_t starter = std::u32string::npos;
  uint32_t last_cc = 0;
  for (char32_t c : d) {
    const uint32_t cc = combining_class(c);
    if (starter != std::u32string::npos) {
      const bool blocked = out.size() - 1 != starter && (last_cc == 0 || last_cc >= cc);
      if (!blocked) {
        if (char32_t comp = compose_pair(out[starter], c); comp != 0) {
          out[starter] = comp;
          continue;
        }
      }
    }
    if (cc == 0) {
      starter = out.size();
      last_cc = 0;
    } else {
      last_cc = cc;
    }
    out.push_back(c);
  }
  return out;
}

void lower_append(char32_t cp, u32string& out) {
  const uint32_t* r = find_row<4>(DRAGD3D_TABLE(kLower), cp);
  if (r == nullptr) {
    out.push_back(cp);
    return;
  }
  for (int k = 1; k < 4 && r[k] != 0; ++k) out.push_back(r[k]);
}

bool is_cjk(char32_t cp) {
  return (cp >= 0x4E00 && cp <= 0x9FFF) || (cp >= 0x3400 && cp <= 0x4DBF) || (cp >= 0x20000 && cp <= 0x2A6DF) ||
         (cp >= 0x2A700 && cp <= 0x2B73F) || (cp >= 0x2B740 && cp <= 0x2B81F) || (cp >= 0x2B820 && cp <= 0x2CEAF) ||
         (cp >= 0xF900 && cp <= 0xFAFF) || (cp >= 0x2F800 && cp <= 0x2FA1F);
}

// ---- BPE helpers -----------------------------------------------------------------------------

/// GPT-2 bytes_to_unicode: every byte to a printable code point, as UTF-8 strings.
const std::array<std::string, 256>& byte_encoder() {
  static const std::array<std::string, 256> table = [] {
    std::array<std::string, 256> t;
    int n = 0;
    for (int b = 0; b < 256; ++b) {
      const bool printable = (b >= '!' && b <= '~') || (b >= 0xA1 && b <= 0xAC) || (b >= 0xAE && b <= 0xFF);
      std::string s;
      utf8_append(s, static_cast<char32_t>(printable ? b : 256 + n++));
      t[static_cast<size_t>(b)] = s;
    }
    return t;
  }();
  return table;
}

/// The pre-tokeniser regex of CLIPTokenizer on cleaned (lowercased) text:
/// `<\|startoftext\|>|<\|endoftext\|>|'s|'t|'re|'ve|'m|'ll|'d|[\p{L}]+|[\p{N}]|[^\s\p{L}\p{N}]+`.
std::vector<u32string> pre_tokenize(const u32string& t) {
  static const std::vector<u32string> literals = {U"<|startoftext|>", U"<|endoftext|>", U"'s", U"'t", U"'re",
                                                  U"'ve",             U"'m",            U"'ll", U"'d"};
  std::vector<u32string> out;
  size_t i = 0;
  while (i < t.size()) {
    bool matched = false;
    for (const auto& lit : literals) {
      if (t.compare(i, lit.size(), lit) == 0) {
        out.push_back(lit);
        i += lit.size();
        matched = true;
        break;
      }
    }
    if (matched) continue;
    const CharClass c = char_class(t[i]);
    size_t j = i + 1;
    if (c == kLetter) {
      while (j < t.size() && char_class(t[j]) == kLetter) ++j;
    } else if (c == kNumber) {
      // one digit per token
    } else if (c == kSpace) {
      ++i;
      continue;
    } else {
      auto other = [&](size_t k) {
        const CharClass ck = char_class(t[k]);
        return ck != kLetter && ck != kNumber && ck != kSpace;
      };
      while (j < t.size() && other(j)) ++j;
    }
    out.push_back(t.substr(i, j - i));
    i = j;
  }
  return out;
}

nlohmann::json read_json(const fs::path& p) {
  std::ifstream is(p);
  if (!is) throw ModelLoadError(fmt::format("{}: cannot open", p.string()));
  try {
    return nlohmann::json::parse(is);
  } catch (const nlohmann::json::exception& e) {
    throw ModelLoadError(fmt::format("{}: invalid JSON ({})", p.string(), e.what()));
  }
}

/// A special token given as a string or an {"content": ...} (AddedToken) object.
std::string token_content(const nlohmann::json& v, const fs::path& file, const std::string& field) {
  if (v.is_string()) return v.get<std::string>();
  if (v.is_object() && v.contains("content") && v["content"].is_string()) return v["content"].get<std::string>();
  throw ModelLoadError(fmt::format("{}: {} must be a string or an object with \"content\"", file.string(), field));
}

}  // namespace

std::string CLIPTokenizer::clean_text(const std::string& text) {
  // _clean_text: drop NUL, U+FFFD and control/format characters; whitespace becomes " ".
  u32string cleaned;
  for (char32_t c : utf8_decode(text)) {
    if (c == 0 || c == 0xFFFD) continue;
    const CharClass cc = char_class(c);
    if (cc == kRemoved) continue;
    if (is_cjk(c)) {  // _tokenize_chinese_chars
      cleaned.push_back(' ');
      cleaned.push_back(c);
      cleaned.push_back(' ');
      continue;
    }
    cleaned.push_back(cc == kSpace ? char32_t(' ') : c);
  }
  const u32string normalized = nfc(cleaned);
  // whitespace_tokenize, then lowercase each word (no accent stripping, no punctuation split).
  std::string out;
  size_t i = 0;
  while (i < normalized.size()) {
    while (i < normalized.size() && char_class(normalized[i]) == kSpace) ++i;
    if (i >= normalized.size()) break;
    size_t j = i;
    u32string word;
    while (j < normalized.size() && char_class(normalized[j]) != kSpace) lower_append(normalized[j++], word);
    if (!out.empty()) out.push_back(' ');
    out += utf8_encode(word);
    i = j;
  }
  return out;
}

CLIPTokenizer::CLIPTokenizer(const fs::path& dir) {
  const fs::path vocab_path = dir / "vocab.json", merges_path = dir / "merges.txt";
  const fs::path config_path = dir / "tokenizer_config.json", map_path = dir / "special_tokens_map.json";
  const nlohmann::json vocab = read_json(vocab_path);
  if (!vocab.is_object()) throw ModelLoadError(fmt::format("{}: must be an object token -> id", vocab_path.string()));
  for (auto it = vocab.begin(); it != vocab.end(); ++it) {
    if (!it.value().is_number_integer())
      throw ModelLoadError(fmt::format("{}: id of token '{}' is not an integer", vocab_path.string(), it.key()));
    vocab_[it.key()] = it.value().get<int64_t>();
  }

  std::ifstream ms(merges_path);
  if (!ms) throw ModelLoadError(fmt::format("{}: cannot open", merges_path.string()));
  std::string line;
  std::getline(ms, line);  // "#version: ..."
  // CLIPTokenizer keeps at most 49152 − 256 − 2 merges (the original vocabulary size).
  constexpr int kMaxMerges = 49152 - 256 - 2;
  int rank = 0, lineno = 1;
  while (rank < kMaxMerges && std::getline(ms, line)) {
    ++lineno;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) continue;
    const size_t sp = line.find(' ');
    if (sp == std::string::npos || line.find(' ', sp + 1) != std::string::npos)
      throw ModelLoadError(fmt::format("{}: line {} must be two symbols separated by one space", merges_path.string(), lineno));
    merge_ranks_.emplace(line, rank++);
  }

  nlohmann::json config = fs::exists(config_path) ? read_json(config_path) : nlohmann::json::object();
  nlohmann::json smap = fs::exists(map_path) ? read_json(map_path) : nlohmann::json::object();
  auto special = [&](const std::string& field, const std::string& fallback) {
    if (config.contains(field) && !config[field].is_null()) return token_content(config[field], config_path, field);
    if (smap.contains(field) && !smap[field].is_null()) return token_content(smap[field], map_path, field);
    return fallback;
  };
  bos_token_ = special("bos_token", "<|startoftext|>");
  eos_token_ = special("eos_token", "<|endoftext|>");
  unk_token_ = special("unk_token", "<|endoftext|>");
  pad_token_ = special("pad_token", "<|endoftext|>");
  if (config.contains("model_max_length") && config["model_max_length"].is_number_integer())
    model_max_length_ = config["model_max_length"].get<int64_t>();
  // A special token the vocabulary lacks is appended to it, as transformers' add_tokens does.
  for (const auto* tok : {&bos_token_, &eos_token_, &unk_token_})
    if (vocab_.count(*tok) == 0) vocab_.emplace(*tok, static_cast<int64_t>(vocab_.size()));
  unk_id_ = vocab_.at(unk_token_);
  bos_id_ = vocab_.at(bos_token_);
  eos_id_ = vocab_.at(eos_token_);
  set_pad_token(pad_token_);
}

void CLIPTokenizer::set_pad_token(const std::string& token) {
  pad_token_ = token;
  if (vocab_.count(pad_token_) == 0) vocab_.emplace(pad_token_, static_cast<int64_t>(vocab_.size()));
  pad_id_ = vocab_.at(pad_token_);
  special_tokens_ = {bos_token_, eos_token_, unk_token_, pad_token_};
  std::sort(special_tokens_.begin(), special_tokens_.end(),
            [](const std::string& a, const std::string& b) { return a.size() > b.size(); });
  special_tokens_.erase(std::unique(special_tokens_.begin(), special_tokens_.end()), special_tokens_.end());
}

int64_t CLIPTokenizer::token_to_id(const std::string& token) const {
  auto it = vocab_.find(token);
  return it == vocab_.end() ? unk_id_ : it->second;
}

std::vector<std::string> CLIPTokenizer::split_special(const std::string& text) const {
  // The special tokens never overlap, so a left-to-right longest-first scan equals the trie split.
  std::vector<std::string> parts;
  std::string current;
  size_t i = 0;
  while (i < text.size()) {
    bool hit = false;
    for (const auto& s : special_tokens_) {
      if (!s.empty() && text.compare(i, s.size(), s) == 0) {
        if (!current.empty()) parts.push_back(std::move(current));
        current.clear();
        parts.push_back("\x01" + s);  // marked as special
        i += s.size();
        hit = true;
        break;
      }
    }
    if (!hit) current.push_back(text[i++]);
  }
  if (!current.empty()) parts.push_back(std::move(current));
  return parts;
}

std::vector<std::string> CLIPTokenizer::bpe(const std::string& word) const {
  // Symbols: the byte-mapped characters, the last one with "</w>".
  std::vector<std::string> symbols;
  const u32string chars = utf8_decode(word);
  for (size_t k = 0; k < chars.size(); ++k) {
    std::string s;
    utf8_append(s, chars[k]);
    if (k + 1 == chars.size()) s += "</w>";
    symbols.push_back(std::move(s));
  }
  while (symbols.size() > 1) {
    int best = std::numeric_limits<int>::max();
    size_t best_i = 0;
    for (size_t k = 0; k + 1 < symbols.size(); ++k) {
      auto it = merge_ranks_.find(symbols[k] + " " + symbols[k + 1]);
      if (it != merge_ranks_.end() && it->second < best) {
        best = it->second;
        best_i = k;
      }
    }
    if (best == std::numeric_limits<int>::max()) break;
    const std::string first = symbols[best_i], second = symbols[best_i + 1];
    std::vector<std::string> merged;
    for (size_t k = 0; k < symbols.size();) {
      if (k + 1 < symbols.size() && symbols[k] == first && symbols[k + 1] == second) {
        merged.push_back(first + second);
        k += 2;
      } else {
        merged.push_back(symbols[k++]);
      }
    }
    symbols = std::move(merged);
  }
  return symbols;
}

std::vector<std::string> CLIPTokenizer::tokenize(const std::string& text) const {
  std::vector<std::string> tokens;
  const auto& enc = byte_encoder();
  for (const auto& part : split_special(text)) {
    if (!part.empty() && part[0] == '\x01') {
      tokens.push_back(part.substr(1));
      continue;
    }
    for (const auto& piece : pre_tokenize(utf8_decode(clean_text(part)))) {
      std::string mapped;
      for (unsigned char b : utf8_encode(piece)) mapped += enc[b];
      for (auto& s : bpe(mapped)) tokens.push_back(std::move(s));
    }
  }
  return tokens;
}

std::vector<int64_t> CLIPTokenizer::encode(const std::string& text) const {
  std::vector<int64_t> ids{bos_id_};
  for (const auto& t : tokenize(text)) ids.push_back(token_to_id(t));
  ids.push_back(eos_id_);
  return ids;
}

std::vector<int64_t> CLIPTokenizer::encode_padded(const std::string& text, int64_t max_length) const {
  if (max_length < 0) max_length = model_max_length_;
  DRAGD3D_CHECK(max_length >= 2, "CLIPTokenizer: max_length must be at least 2, got {}", max_length);
  std::vector<int64_t> ids = encode(text);
  if (static_cast<int64_t>(ids.size()) > max_length) {
    ids.resize(static_cast<size_t>(max_length));
    ids.back() = eos_id_;
  }
  ids.resize(static_cast<size_t>(max_length), pad_id_);
  return ids;
}

at::Tensor CLIPTokenizer::encode_batch(const std::vector<std::string>& texts, int64_t max_length) const {
  if (max_length < 0) max_length = model_max_length_;
  auto out = torch::empty({static_cast<int64_t>(texts.size()), max_length}, torch::kInt64);
  auto acc = out.accessor<int64_t, 2>();
  for (size_t n = 0; n < texts.size(); ++n) {
    const auto ids = encode_padded(texts[n], max_length);
    for (int64_t k = 0; k < max_length; ++k) acc[static_cast<int64_t>(n)][k] = ids[static_cast<size_t>(k)];
  }
  return out;
}

}  // namespace dragd3d
