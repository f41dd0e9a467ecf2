// Images: an owning, contiguous, row-major buffer and a light view over one.
//
// Pixel (0, 0) is the centre of the top-left pixel; u (column) grows to the right and
// v (row) grows downwards. Intensities are in the image's own units (counts).
#pragma once

#include <cstdint>
#include <vector>

#include "semvis/core/check.h"

namespace semvis {

struct Rgb8 {
  std::uint8_t r = 0, g = 0, b = 0;
};

template <typename T>
class ImageView;

template <typename T>
class Image {
 public:
  Image() = default;
  Image(int width, int height, T fill = T{}) { Resize(width, height, fill); }

  void Resize(int width, int height, T fill = T{}) {
    SEMVIS_CHECK(width >= 0 && height >= 0,
                 "image size must be non-negative, got " << width << "x" << height);
    width_ = width;
    height_ = height;
    data_.assign(static_cast<std::size_t>(width) * static_cast<std::size_t>(height), fill);
  }

  int width() const { return width_; }
  int height() const { return height_; }
  bool empty() const { return data_.empty(); }
  std::size_t size() const { return data_.size(); }

  T& operator()(int u, int v) { return data_[Index(u, v)]; }
  const T& operator()(int u, int v) const { return data_[Index(u, v)]; }
  T* row(int v) { return data_.data() + static_cast<std::size_t>(v) * width_; }
  const T* row(int v) const { return data_.data() + static_cast<std::size_t>(v) * width_; }
  T* data() { return data_.data(); }
  const T* data() const { return data_.data(); }
  bool Contains(int u, int v) const { return u >= 0 && v >= 0 && u < width_ && v < height_; }

  ImageView<T> view() const;

 private:
  std::size_t Index(int u, int v) const {
    return static_cast<std::size_t>(v) * static_cast<std::size_t>(width_) +
           static_cast<std::size_t>(u);
  }

  int width_ = 0;
  int height_ = 0;
  std::vector<T> data_;
};

// A non-owning read-only view; `stride` is in elements. Valid while the buffer lives.
template <typename T>
class ImageView {
 public:
  ImageView() = default;
  ImageView(const T* data, int width, int height, int stride)
      : data_(data), width_(width), height_(height), stride_(stride) {}

  int width() const { return width_; }
  int height() const { return height_; }
  int stride() const { return stride_; }
  bool empty() const { return width_ == 0 || height_ == 0; }
  const T& operator()(int u, int v) const {
    return data_[static_cast<std::size_t>(v) * stride_ + u];
  }
  const T* row(int v) const { return data_ + static_cast<std::size_t>(v) * stride_; }
  bool Contains(int u, int v) const { return u >= 0 && v >= 0 && u < width_ && v < height_; }

 private:
  const T* data_ = nullptr;
  int width_ = 0;
  int height_ = 0;
  int stride_ = 0;
};

template <typename T>
ImageView<T> Image<T>::view() const {
  return ImageView<T>(data_.data(), width_, height_, width_);
}

using ImageU8 = Image<std::uint8_t>;
using ImageU16 = Image<std::uint16_t>;
using ImageF32 = Image<float>;
using ImageRgb8 = Image<Rgb8>;

}  // namespace semvis
