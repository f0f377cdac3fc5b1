// A minimal owning 2D image, row-major, used at module boundaries instead of cv::Mat so that
// modules which do not need OpenCV (sim, eval) never see it.
#pragma once
#include <cstddef>
#include <vector>

namespace sltwin {

template <class T>
struct Image {
  int width = 0, height = 0;
  std::vector<T> data;

  Image() = default;
  Image(int w, int h, T fill = T{}) : width(w), height(h), data(std::size_t(w) * h, fill) {}
  T& operator()(int x, int y) { return data[std::size_t(y) * width + x]; }
  const T& operator()(int x, int y) const { return data[std::size_t(y) * width + x]; }
  T* row(int y) { return data.data() + std::size_t(y) * width; }
  const T* row(int y) const { return data.data() + std::size_t(y) * width; }
  std::size_t size() const { return data.size(); }
  bool empty() const { return data.empty(); }
  bool same_size(int w, int h) const { return width == w && height == h; }
};

using ImageF = Image<float>;
using ImageU16 = Image<unsigned short>;
using ImageU8 = Image<unsigned char>;

}  // namespace sltwin
