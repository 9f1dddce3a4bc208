#include "dragd3d/render/image_io.h"

#include <ATen/ATen.h>

#include <ostream>

#include "dragd3d/core/atomic_file.h"
#include "dragd3d/core/check.h"

// stb is compiled here with static linkage, so another module embedding it cannot clash.
#define STB_IMAGE_STATIC
#define STB_IMAGE_IMPLEMENTATION
#define STBIW_STATIC
#define STB_IMAGE_WRITE_IMPLEMENTATION
#include <stb_image.h>
#include <stb_image_write.h>

namespace dragd3d {

Image::Image(int w, int h, int c, std::uint8_t fill)
    : width(w), height(h), channels(c), pixels(static_cast<size_t>(w) * h * c, fill) {}

Image read_png(const std::filesystem::path& path) {
  int w = 0, h = 0, c = 0;
  unsigned char* data = stbi_load(path.string().c_str(), &w, &h, &c, 0);
  if (!data) throw IoError(fmt::format("{}: cannot read image ({})", path.string(), stbi_failure_reason()));
  Image img(w, h, c);
  std::copy(data, data + static_cast<size_t>(w) * h * c, img.pixels.begin());
  stbi_image_free(data);
  return img;
}

std::string encode_png(const Image& image) {
  DRAGD3D_CHECK(image.width > 0 && image.height > 0 && image.channels >= 1 && image.channels <= 4 &&
                    image.pixels.size() == static_cast<size_t>(image.width) * image.height * image.channels,
                "image must be non-empty with 1..4 channels, got {}x{}x{}", image.width, image.height, image.channels);
  std::string png;
  auto sink = [](void* ctx, void* data, int size) { static_cast<std::string*>(ctx)->append(static_cast<char*>(data), size); };
  if (!stbi_write_png_to_func(sink, &png, image.width, image.height, image.channels, image.pixels.data(),
                              image.width * image.channels))
    throw IoError("PNG encoding failed");
  return png;
}

void write_png(const std::filesystem::path& path, const Image& image) {
  std::string png;
  try {
    png = encode_png(image);
  } catch (const InvalidInput& e) {
    throw InvalidInput(fmt::format("write_png: {}: {}", path.string(), e.what()));
  } catch (const IoError&) {
    throw IoError(fmt::format("{}: PNG encoding failed", path.string()));
  }
  write_file_atomic(path, [&](std::ostream& os) { os.write(png.data(), static_cast<std::streamsize>(png.size())); });
}

at::Tensor image_to_tensor(const Image& image) {
  at::Tensor t = at::empty({image.height, image.width, image.channels}, at::kByte);
  std::copy(image.pixels.begin(), image.pixels.end(), t.data_ptr<std::uint8_t>());
  return t.to(at::kFloat) / 255.0;
}

Image tensor_to_image(const at::Tensor& hwc) {
  DRAGD3D_CHECK(hwc.defined() && hwc.dim() == 3 && hwc.size(2) >= 1 && hwc.size(2) <= 4,
                "tensor_to_image: expected [H, W, C] with C in 1..4");
  const at::Tensor b = (hwc.detach().to(at::kCPU, at::kFloat).clamp(0, 1) * 255.0).round().to(at::kByte).contiguous();
  Image img(static_cast<int>(b.size(1)), static_cast<int>(b.size(0)), static_cast<int>(b.size(2)));
  std::copy(b.data_ptr<std::uint8_t>(), b.data_ptr<std::uint8_t>() + b.numel(), img.pixels.begin());
  return img;
}

}  // namespace dragd3d
