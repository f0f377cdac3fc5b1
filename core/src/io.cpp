#include "sltwin/core/io.h"
#include "sltwin/core/limits.h"

#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <ImfOutputFile.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <unistd.h>

#include "sltwin/core/error.h"

namespace sltwin {


void write_png16(const fs::path& path, const ImageU16& img) {
  cv::Mat m(img.height, img.width, CV_16UC1, const_cast<unsigned short*>(img.data.data()));
  if (!cv::imwrite(path.string(), m)) throw std::runtime_error("cannot write " + path.string());
}

void write_png8(const fs::path& path, const ImageU8& img) {
  cv::Mat m(img.height, img.width, CV_8UC1, const_cast<unsigned char*>(img.data.data()));
  if (!cv::imwrite(path.string(), m)) throw std::runtime_error("cannot write " + path.string());
}

std::optional<std::pair<int, int>> png_size(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  unsigned char h[24];
  if (!in.read(reinterpret_cast<char*>(h), sizeof h)) return std::nullopt;
  static const unsigned char sig[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (std::memcmp(h, sig, 8) != 0 || std::memcmp(h + 12, "IHDR", 4) != 0) return std::nullopt;
  const auto be32 = [&](int o) {
    return (std::uint32_t(h[o]) << 24) | (std::uint32_t(h[o + 1]) << 16) | (std::uint32_t(h[o + 2]) << 8) | h[o + 3];
  };
  const std::uint32_t w = be32(16), hh = be32(20);
  if (w == 0 || hh == 0 || w > 0x7fffffffu || hh > 0x7fffffffu) return std::nullopt;
  return std::pair<int, int>{int(w), int(hh)};
}

ImageU16 read_png16(const fs::path& path) {
  if (!path_exists(path)) throw_input(path.string(), "", "file is missing");
  const auto size = png_size(path);
  if (!size) throw_input(path.string(), "", "not a PNG file");
  if (const std::string p = limits::image_size_problem(size->first, size->second); !p.empty())
    throw_input(path.string(), "", p);
  cv::Mat m;
  try {
    m = cv::imread(path.string(), cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    throw_input(path.string(), "", "not a readable image: " + e.msg);
  }
  if (m.empty()) throw_input(path.string(), "", "not a readable image");
  if (m.type() != CV_16UC1) throw_input(path.string(), "", "expected a 16-bit single-channel PNG");
  ImageU16 img(m.cols, m.rows);
  for (int y = 0; y < m.rows; ++y)
    std::memcpy(img.row(y), m.ptr<unsigned short>(y), sizeof(unsigned short) * m.cols);
  return img;
}

ImageU8 read_png8(const fs::path& path) {
  if (!path_exists(path)) throw_input(path.string(), "", "file is missing");
  cv::Mat m = cv::imread(path.string(), cv::IMREAD_UNCHANGED);
  if (m.empty() || m.type() != CV_8UC1)
    throw_input(path.string(), "", "expected an 8-bit single-channel PNG");
  ImageU8 img(m.cols, m.rows);
  for (int y = 0; y < m.rows; ++y) std::memcpy(img.row(y), m.ptr<unsigned char>(y), m.cols);
  return img;
}

void write_exr(const fs::path& path, const std::vector<const ImageF*>& planes,
               const std::vector<std::string>& channels) {
  if (planes.empty() || planes.size() != channels.size())
    throw std::logic_error("write_exr: planes and channel names differ");
  const int w = planes[0]->width, h = planes[0]->height;
  Imf::Header header(w, h);
  Imf::FrameBuffer fb;
  for (std::size_t i = 0; i < planes.size(); ++i) {
    header.channels().insert(channels[i], Imf::Channel(Imf::FLOAT));
    fb.insert(channels[i], Imf::Slice(Imf::FLOAT, (char*)planes[i]->data.data(), sizeof(float),
                                      sizeof(float) * w));
  }
  try {
    Imf::OutputFile file(path.c_str(), header);
    file.setFrameBuffer(fb);
    file.writePixels(h);
  } catch (const std::exception& e) {
    throw std::runtime_error("cannot write " + path.string() + ": " + e.what());
  }
}

ImageF read_exr(const fs::path& path, const std::string& channel) {
  if (!path_exists(path)) throw_input(path.string(), "", "file is missing");
  try {
    Imf::InputFile file(path.c_str());
    const auto dw = file.header().dataWindow();
    const int w = dw.max.x - dw.min.x + 1, h = dw.max.y - dw.min.y + 1;
    std::string ch = channel;
    if (ch.empty()) ch = file.header().channels().begin().name();
    if (!file.header().channels().findChannel(ch))
      throw_input(path.string(), ch, "EXR channel is missing");
    ImageF img(w, h);
    Imf::FrameBuffer fb;
    fb.insert(ch, Imf::Slice(Imf::FLOAT,
                             (char*)(img.data.data() - dw.min.x - std::size_t(dw.min.y) * w),
                             sizeof(float), sizeof(float) * w));
    file.setFrameBuffer(fb);
    file.readPixels(dw.min.y, dw.max.y);
    return img;
  } catch (const InputError&) {
    throw;
  } catch (const std::exception& e) {
    throw_input(path.string(), "", std::string("not a readable EXR: ") + e.what());
  }
}

void write_ply_organized(const fs::path& path, int width, int height,
                         const std::vector<PlyVertex>& v) {
  std::ofstream out(path, std::ios::binary);
  if (!out) throw std::runtime_error("cannot write " + path.string());
  out << "ply\nformat binary_little_endian 1.0\n"
      << "comment sltwin organized point cloud, left-camera frame, metres\n"
      << "comment width " << width << "\ncomment height " << height << "\n"
      << "obj_info width " << width << " height " << height << "\n"
      << "element vertex " << v.size() << "\n"
      << "property float x\nproperty float y\nproperty float z\n"
      << "property float score\nproperty uchar valid\nend_header\n";
  for (const auto& p : v) {
    out.write(reinterpret_cast<const char*>(&p.x), 4);
    out.write(reinterpret_cast<const char*>(&p.y), 4);
    out.write(reinterpret_cast<const char*>(&p.z), 4);
    out.write(reinterpret_cast<const char*>(&p.score), 4);
    out.write(reinterpret_cast<const char*>(&p.valid), 1);
  }
  if (!out) throw std::runtime_error("cannot write " + path.string());
}

std::vector<PlyVertex> read_ply_organized(const fs::path& path, int* width, int* height) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw_input(path.string(), "", "cannot open the point cloud");
  std::string line;
  long count = -1;
  int w = 0, h = 0;
  std::vector<std::string> props;
  bool binary = false;
  while (std::getline(in, line) && line != "end_header") {
    std::istringstream ls(line);
    std::string key;
    ls >> key;
    if (key == "format") binary = line.find("binary_little_endian") != std::string::npos;
    else if (key == "element") {
      std::string what;
      ls >> what >> count;
      if (what != "vertex") throw_input(path.string(), "element", "expected a single 'vertex' element");
    } else if (key == "property") {
      std::string type, name;
      ls >> type >> name;
      props.push_back(type + " " + name);
    } else if (key == "obj_info") {
      std::string a, b;
      ls >> a >> w >> b >> h;
    }
  }
  const std::vector<std::string> expected{"float x", "float y", "float z", "float score", "uchar valid"};
  if (!binary || props != expected || count < 0)
    throw_input(path.string(), "header", "not an sltwin organised cloud (binary little-endian x y z score valid)");
  std::vector<PlyVertex> v(count);
  for (auto& p : v) {
    in.read(reinterpret_cast<char*>(&p.x), 4);
    in.read(reinterpret_cast<char*>(&p.y), 4);
    in.read(reinterpret_cast<char*>(&p.z), 4);
    in.read(reinterpret_cast<char*>(&p.score), 4);
    in.read(reinterpret_cast<char*>(&p.valid), 1);
  }
  if (!in) throw_input(path.string(), "vertex", "file ends before its " + std::to_string(count) + " vertices");
  if (width) *width = w;
  if (height) *height = h;
  return v;
}

void write_colormap_png(const fs::path& path, const ImageF& img, float lo, float hi, float invalid) {
  cv::Mat g(img.height, img.width, CV_8UC1), mask(img.height, img.width, CV_8UC1);
  for (int y = 0; y < img.height; ++y)
    for (int x = 0; x < img.width; ++x) {
      const float v = img(x, y);
      const bool ok = std::isfinite(v) && v != invalid;
      const float t = ok ? std::clamp((v - lo) / (hi - lo), 0.f, 1.f) : 0.f;
      g.at<unsigned char>(y, x) = static_cast<unsigned char>(std::lround(t * 255));
      mask.at<unsigned char>(y, x) = ok ? 255 : 0;
    }
  cv::Mat c;
  cv::applyColorMap(g, c, cv::COLORMAP_TURBO);
  c.setTo(cv::Scalar(0, 0, 0), mask == 0);
  if (!cv::imwrite(path.string(), c)) throw std::runtime_error("cannot write " + path.string());
}

void write_preview_png(const fs::path& path, const ImageU16& img, int max_value) {
  ImageU8 out(img.width, img.height);
  for (std::size_t i = 0; i < img.size(); ++i)
    out.data[i] = static_cast<unsigned char>(std::min(255L, std::lround(255.0 * img.data[i] / max_value)));
  write_png8(path, out);
}

nlohmann::json read_json(const fs::path& path) {
  std::ifstream in(path);
  if (!in) throw_input(path.string(), "", "file is missing or unreadable");
  try {
    return nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {  // a syntax error, or a number out of range
    throw_input(path.string(), "", std::string("malformed JSON: ") + e.what());
  }
}

bool path_exists(const fs::path& p) noexcept {
  std::error_code ec;
  return fs::exists(p, ec) && !ec;
}

bool path_is_directory(const fs::path& p) noexcept {
  std::error_code ec;
  return fs::is_directory(p, ec) && !ec;
}

fs::path resolve_relative(const fs::path& base_file, const std::string& rel) {
  fs::path p(rel);
  if (p.is_absolute()) return p;
  return base_file.parent_path() / p;
}

}  // namespace sltwin
