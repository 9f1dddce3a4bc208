// Safetensors reader: an 8-byte little-endian header length, a JSON header, then the data
// section. The file is memory-mapped read-only; tensors are copied out on request.
#include "dragd3d/diffusion/safetensors.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cstring>
#include <limits>
#include <nlohmann/json.hpp>
#include <torch/torch.h>
#include <unordered_map>

#include "dragd3d/core/atomic_file.h"
#include "dragd3d/core/check.h"

namespace dragd3d {
namespace {

/// Bytes per element of a header dtype, or 0 when unsupported by the reader.
size_t dtype_size(const std::string& dtype) {
  if (dtype == "F32" || dtype == "I32") return 4;
  if (dtype == "F16" || dtype == "BF16" || dtype == "I16") return 2;
  if (dtype == "I64" || dtype == "F64") return 8;
  if (dtype == "U8" || dtype == "I8" || dtype == "BOOL") return 1;
  return 0;
}

c10::ScalarType scalar_type(const std::string& dtype) {
  if (dtype == "F32") return torch::kFloat32;
  if (dtype == "F16") return torch::kFloat16;
  if (dtype == "BF16") return torch::kBFloat16;
  if (dtype == "I64") return torch::kInt64;
  if (dtype == "F64") return torch::kFloat64;
  if (dtype == "I32") return torch::kInt32;
  if (dtype == "I16") return torch::kInt16;
  if (dtype == "I8") return torch::kInt8;
  if (dtype == "U8") return torch::kUInt8;
  return torch::kBool;
}

// A header larger than this is certainly corrupt (real checkpoints have < 1 MB headers).
constexpr uint64_t kMaxHeaderBytes = 100ull << 20;

}  // namespace

struct SafeTensorsFile::Impl {
  std::filesystem::path path;
  int fd = -1;
  const uint8_t* map = nullptr;
  size_t map_size = 0;
  const uint8_t* data = nullptr;  // start of the data section
  uint64_t data_size = 0;
  std::vector<std::string> keys;
  std::unordered_map<std::string, Entry> entries;
  std::map<std::string, std::string> metadata;

  ~Impl() {
    if (map != nullptr && map_size > 0) munmap(const_cast<uint8_t*>(map), map_size);
    if (fd >= 0) close(fd);
  }

  [[noreturn]] void fail(const std::string& what) const {
    throw ModelLoadError(fmt::format("{}: {}", path.string(), what));
  }
};

SafeTensorsFile::SafeTensorsFile(const std::filesystem::path& path) : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  m.path = path;
  m.fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (m.fd < 0) m.fail(fmt::format("cannot open safetensors file ({})", std::strerror(errno)));
  struct stat st {};
  if (fstat(m.fd, &st) != 0) m.fail("cannot stat safetensors file");
  const uint64_t file_size = static_cast<uint64_t>(st.st_size);
  if (file_size < 8)
    m.fail(fmt::format("truncated safetensors file: {} bytes, shorter than the 8-byte header length", file_size));
  m.map_size = file_size;
  void* p = mmap(nullptr, m.map_size, PROT_READ, MAP_PRIVATE, m.fd, 0);
  if (p == MAP_FAILED) {
    m.map = nullptr;
    m.fail(fmt::format("cannot memory-map safetensors file ({})", std::strerror(errno)));
  }
  m.map = static_cast<const uint8_t*>(p);

  uint64_t header_len = 0;
  for (int i = 7; i >= 0; --i) header_len = (header_len << 8) | m.map[i];  // little-endian
  if (header_len > kMaxHeaderBytes)
    m.fail(fmt::format("safetensors header length {} is not sane (limit {} bytes); corrupt file?", header_len,
                       kMaxHeaderBytes));
  if (header_len > file_size - 8)
    m.fail(fmt::format("truncated safetensors file: header length {} but only {} bytes follow", header_len,
                       file_size - 8));
  m.data = m.map + 8 + header_len;
  m.data_size = file_size - 8 - header_len;

  nlohmann::json header;
  try {
    header = nlohmann::json::parse(reinterpret_cast<const char*>(m.map + 8),
                                   reinterpret_cast<const char*>(m.map + 8 + header_len));
  } catch (const nlohmann::json::exception& e) {
    m.fail(fmt::format("safetensors header is not valid JSON ({})", e.what()));
  }
  if (!header.is_object()) m.fail("safetensors header is not a JSON object");

  struct Range {
    uint64_t begin, end;
    std::string key;
  };
  std::vector<Range> ranges;
  for (auto it = header.begin(); it != header.end(); ++it) {
    const std::string& key = it.key();
    const auto& v = it.value();
    if (key == "__metadata__") {
      if (!v.is_object()) m.fail("__metadata__ is not an object");
      for (auto mt = v.begin(); mt != v.end(); ++mt) {
        if (!mt.value().is_string()) m.fail(fmt::format("__metadata__.{} is not a string", mt.key()));
        m.metadata[mt.key()] = mt.value().get<std::string>();
      }
      continue;
    }
    if (!v.is_object() || !v.contains("dtype") || !v.contains("shape") || !v.contains("data_offsets") ||
        !v["dtype"].is_string() || !v["shape"].is_array() || !v["data_offsets"].is_array() ||
        v["data_offsets"].size() != 2)
      m.fail(fmt::format("tensor '{}': header entry must have dtype, shape and data_offsets [begin, end]", key));
    Entry e;
    e.dtype = v["dtype"].get<std::string>();
    const size_t esize = dtype_size(e.dtype);
    if (esize == 0) m.fail(fmt::format("tensor '{}': unknown dtype '{}'", key, e.dtype));
    uint64_t numel = 1;
    for (const auto& d : v["shape"]) {
      if (!d.is_number_integer() || d.get<int64_t>() < 0)
        m.fail(fmt::format("tensor '{}': shape entries must be non-negative integers", key));
      const auto dim = d.get<uint64_t>();
      if (dim != 0 && numel > std::numeric_limits<uint64_t>::max() / dim / esize)
        m.fail(fmt::format("tensor '{}': shape overflows", key));
      numel *= dim;
      e.shape.push_back(static_cast<int64_t>(dim));
    }
    for (const auto& o : v["data_offsets"])
      if (!o.is_number_unsigned() && !(o.is_number_integer() && o.get<int64_t>() >= 0))
        m.fail(fmt::format("tensor '{}': data_offsets must be non-negative integers", key));
    e.begin = v["data_offsets"][0].get<uint64_t>();
    e.end = v["data_offsets"][1].get<uint64_t>();
    if (e.end < e.begin) m.fail(fmt::format("tensor '{}': data_offsets [{}, {}] are reversed", key, e.begin, e.end));
    if (e.end > m.data_size)
      m.fail(fmt::format("tensor '{}': data_offsets [{}, {}] past the end of the data section ({} bytes); "
                         "truncated or corrupt file",
                         key, e.begin, e.end, m.data_size));
    if (e.end - e.begin != numel * esize)
      m.fail(fmt::format("tensor '{}': {} bytes in data_offsets but dtype {} x shape [{}] needs {}", key,
                         e.end - e.begin, e.dtype, fmt::join(e.shape, ", "), numel * esize));
    m.keys.push_back(key);
    m.entries.emplace(key, std::move(e));
  }
  for (const auto& k : m.keys) ranges.push_back({m.entries.at(k).begin, m.entries.at(k).end, k});
  std::sort(ranges.begin(), ranges.end(), [](const Range& a, const Range& b) {
    return a.begin != b.begin ? a.begin < b.begin : a.end < b.end;
  });
  for (size_t i = 1; i < ranges.size(); ++i)
    if (ranges[i].begin < ranges[i - 1].end)
      m.fail(fmt::format("tensors '{}' and '{}' overlap in the data section", ranges[i - 1].key, ranges[i].key));
  // Keys in data order: nlohmann sorts object keys, the data offsets keep the writer's order.
  m.keys.clear();
  for (auto& r : ranges) m.keys.push_back(std::move(r.key));
}

SafeTensorsFile::~SafeTensorsFile() = default;

const std::filesystem::path& SafeTensorsFile::path() const { return impl_->path; }
const std::vector<std::string>& SafeTensorsFile::keys() const { return impl_->keys; }
bool SafeTensorsFile::contains(const std::string& key) const { return impl_->entries.count(key) > 0; }

const SafeTensorsFile::Entry& SafeTensorsFile::entry(const std::string& key) const {
  auto it = impl_->entries.find(key);
  if (it == impl_->entries.end()) impl_->fail(fmt::format("no tensor '{}'", key));
  return it->second;
}

const std::map<std::string, std::string>& SafeTensorsFile::metadata() const { return impl_->metadata; }

at::Tensor SafeTensorsFile::tensor(const std::string& key) const {
  const Entry& e = entry(key);
  if (e.dtype != "F32" && e.dtype != "F16" && e.dtype != "BF16" && e.dtype != "I64" && e.dtype != "F64" &&
      e.dtype != "I32" && e.dtype != "U8" && e.dtype != "I8" && e.dtype != "I16" && e.dtype != "BOOL")
    impl_->fail(fmt::format("tensor '{}': unsupported dtype '{}'", key, e.dtype));
  auto out = torch::empty(e.shape, torch::TensorOptions().dtype(scalar_type(e.dtype)));
  if (e.end > e.begin) std::memcpy(out.data_ptr(), impl_->data + e.begin, e.end - e.begin);
  return out;
}

}  // namespace dragd3d

namespace dragd3d {

void write_safetensors(const std::filesystem::path& path,
                       const std::vector<std::pair<std::string, at::Tensor>>& tensors,
                       const std::map<std::string, std::string>& metadata) {
  nlohmann::ordered_json header = nlohmann::ordered_json::object();
  if (!metadata.empty()) header["__metadata__"] = metadata;
  std::vector<at::Tensor> data;
  uint64_t offset = 0;
  for (const auto& [name, t] : tensors) {
    std::string dtype;
    switch (t.scalar_type()) {
      case torch::kFloat32: dtype = "F32"; break;
      case torch::kFloat16: dtype = "F16"; break;
      case torch::kBFloat16: dtype = "BF16"; break;
      case torch::kFloat64: dtype = "F64"; break;
      case torch::kInt64: dtype = "I64"; break;
      case torch::kInt32: dtype = "I32"; break;
      case torch::kUInt8: dtype = "U8"; break;
      default:
        throw InvalidInput(fmt::format("{}: tensor '{}': unsupported dtype {} for safetensors", path.string(), name,
                                       c10::toString(t.scalar_type())));
    }
    auto c = t.detach().to(torch::kCPU).contiguous();
    const uint64_t bytes = static_cast<uint64_t>(c.numel()) * c.element_size();
    header[name] = {{"dtype", dtype}, {"shape", c.sizes().vec()}, {"data_offsets", {offset, offset + bytes}}};
    offset += bytes;
    data.push_back(c);
  }
  std::string h = header.dump();
  while ((h.size() + 8) % 8 != 0) h.push_back(' ');  // data section aligned to 8 bytes
  write_file_atomic(path, [&](std::ostream& os) {
    uint64_t n = h.size();
    char len[8];
    for (int i = 0; i < 8; ++i) len[i] = static_cast<char>((n >> (8 * i)) & 0xff);
    os.write(len, 8);
    os.write(h.data(), static_cast<std::streamsize>(h.size()));
    for (const auto& c : data)
      os.write(static_cast<const char*>(c.data_ptr()), static_cast<std::streamsize>(c.numel() * c.element_size()));
  });
}

}  // namespace dragd3d
