#include "sltwin/core/io.h"
#include "sltwin/core/limits.h"

#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <ImfIO.h>
#include <ImfOutputFile.h>
#include <Iex.h>
#include <fcntl.h>
#include <sys/stat.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <unistd.h>

#include "sltwin/core/error.h"
#include "sltwin/core/input_file.h"

namespace sltwin {


void write_png16(const fs::path& path, const ImageU16& img) {
  cv::Mat m(img.height, img.width, CV_16UC1, const_cast<unsigned short*>(img.data.data()));
  if (!cv::imwrite(path.string(), m)) throw std::runtime_error("cannot write " + path.string());
}

void write_png8(const fs::path& path, const ImageU8& img) {
  cv::Mat m(img.height, img.width, CV_8UC1, const_cast<unsigned char*>(img.data.data()));
  if (!cv::imwrite(path.string(), m)) throw std::runtime_error("cannot write " + path.string());
}

namespace {
// Width and height from the IHDR chunk at the start of a PNG's bytes.
std::optional<std::pair<int, int>> png_header_size(const unsigned char* h, std::size_t n) {
  static const unsigned char sig[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (n < 24 || std::memcmp(h, sig, 8) != 0 || std::memcmp(h + 12, "IHDR", 4) != 0) return std::nullopt;
  const auto be32 = [&](int o) {
    return (std::uint32_t(h[o]) << 24) | (std::uint32_t(h[o + 1]) << 16) | (std::uint32_t(h[o + 2]) << 8) | h[o + 3];
  };
  const std::uint32_t w = be32(16), hh = be32(20);
  if (w == 0 || hh == 0 || w > 0x7fffffffu || hh > 0x7fffffffu) return std::nullopt;
  return std::pair<int, int>{int(w), int(hh)};
}

// The PNG's bytes (bounded: core/input_file.h), its header checked against the image limits
// before anything is decoded, then decoded from memory.
cv::Mat decode_png(const fs::path& path) {
  const std::string bytes = read_input_file(path, FileKind::png);
  const auto size = png_header_size(reinterpret_cast<const unsigned char*>(bytes.data()), bytes.size());
  if (!size) throw_input(path.string(), "", "not a PNG file");
  if (const std::string p = limits::image_size_problem(size->first, size->second); !p.empty())
    throw_input(path.string(), "", p);
  cv::Mat m;
  try {
    m = cv::imdecode(cv::Mat(1, int(bytes.size()), CV_8UC1, const_cast<char*>(bytes.data())), cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    throw_input(path.string(), "", "not a readable image: " + e.msg);
  }
  if (m.empty()) throw_input(path.string(), "", "not a readable image");
  return m;
}
}  // namespace

std::optional<std::pair<int, int>> png_size(const fs::path& path) {
  // Only a regular file within the limit is peeked at: a FIFO's bytes would be consumed, and a
  // device or directory is refused by the reader that follows.
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0 || !S_ISREG(st.st_mode) || !input_file_problem(path, FileKind::png).empty())
    return std::nullopt;
  const int fd = ::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) return std::nullopt;
  unsigned char h[24];
  const ssize_t n = ::read(fd, h, sizeof h);
  ::close(fd);
  return n == ssize_t(sizeof h) ? png_header_size(h, sizeof h) : std::nullopt;
}

ImageU16 read_png16(const fs::path& path) {
  const cv::Mat m = decode_png(path);
  if (m.type() != CV_16UC1) throw_input(path.string(), "", "expected a 16-bit single-channel PNG");
  ImageU16 img(m.cols, m.rows);
  for (int y = 0; y < m.rows; ++y)
    std::memcpy(img.row(y), m.ptr<unsigned short>(y), sizeof(unsigned short) * m.cols);
  return img;
}

ImageU16 read_png_dn(const fs::path& path, int* bits) {
  const cv::Mat m = decode_png(path);
  if (m.type() != CV_8UC1 && m.type() != CV_16UC1)
    throw_input(path.string(), "", "expected an 8- or 16-bit single-channel PNG");
  const bool eight = m.type() == CV_8UC1;
  if (bits) *bits = eight ? 8 : 16;
  ImageU16 img(m.cols, m.rows);
  for (int y = 0; y < m.rows; ++y)
    for (int x = 0; x < m.cols; ++x) img(x, y) = eight ? m.at<unsigned char>(y, x) : m.at<unsigned short>(y, x);
  return img;
}

ImageU8 read_png8(const fs::path& path) {
  const cv::Mat m = decode_png(path);
  if (m.type() != CV_8UC1) throw_input(path.string(), "", "expected an 8-bit single-channel PNG");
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

namespace {
// An EXR held in memory, for OpenEXR (so that the file is read by the bounded reader).
class MemoryStream : public Imf::IStream {
 public:
  MemoryStream(const std::string& bytes, const std::string& name) : Imf::IStream(name.c_str()), b_(bytes) {}
  bool read(char c[], int n) override {
    if (n < 0 || std::uint64_t(n) > b_.size() - pos_) throw Iex::InputExc("unexpected end of file");
    std::memcpy(c, b_.data() + pos_, std::size_t(n));
    pos_ += std::uint64_t(n);
    return pos_ < b_.size();
  }
  std::uint64_t tellg() override { return pos_; }
  void seekg(std::uint64_t pos) override {
    if (pos > b_.size()) throw Iex::InputExc("seek beyond the end of file");
    pos_ = pos;
  }

 private:
  const std::string& b_;
  std::uint64_t pos_ = 0;
};

// The first header's dataWindow (xMin, yMin, xMax, yMax), read from the attribute list before
// OpenEXR sizes anything by it; nullopt where it is not found.
std::optional<std::array<std::int32_t, 4>> exr_data_window(const std::string& b) {
  if (b.size() < 8 || std::memcmp(b.data(), "\x76\x2f\x31\x01", 4) != 0) return std::nullopt;
  std::size_t at = 8;
  const auto cstr = [&](std::string& out) {
    const std::size_t end = b.find('\0', at);
    if (end == std::string::npos || end - at > 255) return false;
    out.assign(b, at, end - at);
    at = end + 1;
    return true;
  };
  for (std::string name, type; cstr(name) && !name.empty() && cstr(type);) {
    if (b.size() - at < 4) return std::nullopt;
    std::int32_t size;
    std::memcpy(&size, b.data() + at, 4);  // little-endian, as the machine
    at += 4;
    if (size < 0 || std::size_t(size) > b.size() - at) return std::nullopt;
    if (name == "dataWindow" && type == "box2i" && size == 16) {
      std::array<std::int32_t, 4> w;
      std::memcpy(w.data(), b.data() + at, 16);
      return w;
    }
    at += std::size_t(size);
  }
  return std::nullopt;
}
}  // namespace

ImageF read_exr(const fs::path& path, const std::string& channel) {
  const std::string bytes = read_input_file(path, FileKind::exr);
  // The header's data window against the image limits before OpenEXR or this reader allocates
  // for it; OpenEXR's own limits as a second guard (tiles, other parts).
  if (const auto dw = exr_data_window(bytes)) {
    const double w = double((*dw)[2]) - (*dw)[0] + 1, h = double((*dw)[3]) - (*dw)[1] + 1;
    if (const std::string p = limits::image_size_problem(w, h); !p.empty()) throw_input(path.string(), "dataWindow", p);
  }
  static const bool limited = [] {
    Imf::Header::setMaxImageSize(limits::kMaxImageSide, limits::kMaxImageSide);
    Imf::Header::setMaxTileSize(limits::kMaxImageSide, limits::kMaxImageSide);
    return true;
  }();
  (void)limited;
  try {
    MemoryStream stream(bytes, path.string());
    Imf::InputFile file(stream);
    const auto dw = file.header().dataWindow();
    const std::int64_t w = std::int64_t(dw.max.x) - dw.min.x + 1, h = std::int64_t(dw.max.y) - dw.min.y + 1;
    limits::check_image_size(path.string(), "dataWindow", w, h);
    std::string ch = channel;
    if (ch.empty()) ch = file.header().channels().begin().name();
    if (!file.header().channels().findChannel(ch))
      throw_input(path.string(), ch, "EXR channel is missing");
    ImageF img(static_cast<int>(w), static_cast<int>(h));
    Imf::FrameBuffer fb;
    fb.insert(ch, Imf::Slice(Imf::FLOAT,
                             (char*)(img.data.data() - dw.min.x - std::ptrdiff_t(dw.min.y) * w),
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
  const std::string bytes = read_input_file(path, FileKind::ply);
  std::size_t at = 0;
  long long count = -1;
  int w = 0, h = 0;
  std::vector<std::string> props;
  bool binary = false, ended = false;
  // The header: lines up to end_header, within the first MiB.
  while (at < bytes.size() && at < (1u << 20)) {
    const std::size_t nl = bytes.find('\n', at);
    if (nl == std::string::npos) break;
    std::string line = bytes.substr(at, nl - at);
    at = nl + 1;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line == "end_header") {
      ended = true;
      break;
    }
    std::istringstream ls(line);
    std::string key;
    ls >> key;
    if (key == "format") binary = line.find("binary_little_endian") != std::string::npos;
    else if (key == "element") {
      std::string what;
      ls >> what >> count;
      if (what != "vertex") throw_input(path.string(), "element", "expected a single 'vertex' element");
      if (!ls) count = -1;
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
  if (!ended || !binary || props != expected || count < 0)
    throw_input(path.string(), "header", "not an sltwin organised cloud (binary little-endian x y z score valid)");
  // The count against the limit and against the bytes the file holds, before allocating.
  constexpr std::size_t kVertexBytes = 17;
  if (count > limits::kMaxPlyVertices)
    throw_input(path.string(), "element vertex",
                std::to_string(count) + " vertices is beyond the limit of " + std::to_string(limits::kMaxPlyVertices) +
                    " (one per pixel of the largest image, docs/limits.md)");
  if (std::size_t(count) * kVertexBytes > bytes.size() - at)
    throw_input(path.string(), "vertex",
                "file ends before its " + std::to_string(count) + " vertices (" +
                    std::to_string(std::size_t(count) * kVertexBytes) + " bytes of data, " +
                    std::to_string(bytes.size() - at) + " in the file)");
  std::vector<PlyVertex> v(static_cast<std::size_t>(count));
  const char* p = bytes.data() + at;
  for (auto& q : v) {
    std::memcpy(&q.x, p, 4);
    std::memcpy(&q.y, p + 4, 4);
    std::memcpy(&q.z, p + 8, 4);
    std::memcpy(&q.score, p + 12, 4);
    std::memcpy(&q.valid, p + 16, 1);
    p += kVertexBytes;
  }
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
  const std::string text = read_input_file(path, FileKind::json);
  try {
    return nlohmann::json::parse(text);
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
