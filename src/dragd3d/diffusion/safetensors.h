// Reader for the safetensors format (https://huggingface.co/docs/safetensors): memory-mapped,
// header validated (offsets in range, no overlaps, sizes = dtype × shape), F32/F16/BF16/I64.
// A corrupt or truncated file is a ModelLoadError naming the file and the tensor.
#pragma once

#include <ATen/core/Tensor.h>
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <utility>
#include <string>
#include <vector>

namespace dragd3d {

class SafeTensorsFile {
 public:
  struct Entry {
    std::string dtype;             ///< "F32", "F16", "BF16", "I64", ... as in the header
    std::vector<int64_t> shape;
    uint64_t begin = 0, end = 0;   ///< byte offsets into the data section
  };

  /// Maps `path` and validates its header. \throw ModelLoadError naming the file (and tensor).
  explicit SafeTensorsFile(const std::filesystem::path& path);
  ~SafeTensorsFile();
  SafeTensorsFile(const SafeTensorsFile&) = delete;
  SafeTensorsFile& operator=(const SafeTensorsFile&) = delete;

  const std::filesystem::path& path() const;
  /// Tensor names in file order.
  const std::vector<std::string>& keys() const;
  bool contains(const std::string& key) const;
  const Entry& entry(const std::string& key) const;  ///< \throw ModelLoadError if absent
  /// `__metadata__` string map (empty if none).
  const std::map<std::string, std::string>& metadata() const;

  /// The tensor as a CPU tensor of its stored dtype (a copy; the mapping may be closed after).
  /// \throw ModelLoadError when absent or of an unsupported dtype.
  at::Tensor tensor(const std::string& key) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace dragd3d

namespace dragd3d {

/// Writes `tensors` (CPU, contiguous copies are made; F32/F16/BF16/I64/...) to `path` as a
/// safetensors file, in the order given, with an optional `__metadata__` map; atomic.
/// \throw IoError when the file cannot be written, InvalidInput for an unsupported dtype.
void write_safetensors(const std::filesystem::path& path,
                       const std::vector<std::pair<std::string, at::Tensor>>& tensors,
                       const std::map<std::string, std::string>& metadata = {});

}  // namespace dragd3d
