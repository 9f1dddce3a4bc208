// 8-bit images in memory, PNG writing (atomic, via core/atomic_file.h) and image reading (PNG,
// JPEG and the other formats stb_image knows), and conversion to/from tensors.
#pragma once

#include <ATen/core/Tensor.h>

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace dragd3d {

/// An 8-bit image, rows top to bottom, channels interleaved (1 grey, 3 RGB, 4 RGBA).
struct Image {
  int width = 0, height = 0, channels = 0;
  std::vector<std::uint8_t> pixels;  ///< height·width·channels

  Image() = default;
  Image(int w, int h, int c, std::uint8_t fill = 0);
  std::uint8_t* at(int x, int y) { return pixels.data() + (static_cast<size_t>(y) * width + x) * channels; }
  const std::uint8_t* at(int x, int y) const {
    return pixels.data() + (static_cast<size_t>(y) * width + x) * channels;
  }
};

/// Reads an image file with its own channel count. \throw IoError when it cannot be read.
Image read_png(const std::filesystem::path& path);

/// The PNG file's bytes of `image`. \throw InvalidInput on an empty image or a channel count
/// outside 1..4.
std::string encode_png(const Image& image);

/// Writes `image` as PNG atomically (temporary file + rename). \throw IoError on failure,
/// InvalidInput on an empty image or a channel count outside 1..4.
void write_png(const std::filesystem::path& path, const Image& image);

/// [H, W, C] float32 in [0, 1] (CPU).
at::Tensor image_to_tensor(const Image& image);

/// From [H, W, C] (C in 1..4) floating values in [0, 1] (clamped, rounded to nearest).
/// \throw InvalidInput on another shape.
Image tensor_to_image(const at::Tensor& hwc);

}  // namespace dragd3d
