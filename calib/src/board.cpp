#include "sltwin/calib/board.h"

#include <opencv2/aruco/dictionary.hpp>

#include <algorithm>
#include <array>
#include <cstdint>
#include <mutex>
#include <stdexcept>
#include <string_view>

#include "sltwin/core/yaml.h"

namespace sltwin::calib {

namespace {

struct NamedDictionary {
  std::string_view name;
  int id;
};
constexpr std::array<NamedDictionary, 21> kDictionaries{{
    {"DICT_4X4_50", cv::aruco::DICT_4X4_50},
    {"DICT_4X4_100", cv::aruco::DICT_4X4_100},
    {"DICT_4X4_250", cv::aruco::DICT_4X4_250},
    {"DICT_4X4_1000", cv::aruco::DICT_4X4_1000},
    {"DICT_5X5_50", cv::aruco::DICT_5X5_50},
    {"DICT_5X5_100", cv::aruco::DICT_5X5_100},
    {"DICT_5X5_250", cv::aruco::DICT_5X5_250},
    {"DICT_5X5_1000", cv::aruco::DICT_5X5_1000},
    {"DICT_6X6_50", cv::aruco::DICT_6X6_50},
    {"DICT_6X6_100", cv::aruco::DICT_6X6_100},
    {"DICT_6X6_250", cv::aruco::DICT_6X6_250},
    {"DICT_6X6_1000", cv::aruco::DICT_6X6_1000},
    {"DICT_7X7_50", cv::aruco::DICT_7X7_50},
    {"DICT_7X7_100", cv::aruco::DICT_7X7_100},
    {"DICT_7X7_250", cv::aruco::DICT_7X7_250},
    {"DICT_7X7_1000", cv::aruco::DICT_7X7_1000},
    {"DICT_ARUCO_ORIGINAL", cv::aruco::DICT_ARUCO_ORIGINAL},
    {"DICT_APRILTAG_16h5", cv::aruco::DICT_APRILTAG_16h5},
    {"DICT_APRILTAG_25h9", cv::aruco::DICT_APRILTAG_25h9},
    {"DICT_APRILTAG_36h10", cv::aruco::DICT_APRILTAG_36h10},
    {"DICT_APRILTAG_36h11", cv::aruco::DICT_APRILTAG_36h11},
}};

int dictionary_index(const std::string& name) {
  for (std::size_t i = 0; i < kDictionaries.size(); ++i)
    if (kDictionaries[i].name == name) return int(i);
  return -1;
}

// Inner bits of every marker of one dictionary, row-major, 1 = white.
struct DictionaryBits {
  int size = 0, count = 0;
  std::vector<std::uint8_t> bits;
  bool white(int marker, int row, int col) const {
    return bits[(std::size_t(marker) * size + row) * size + col] != 0;
  }
};

// Decoded once per dictionary: board_albedo runs per ray sample, from many threads.
const DictionaryBits& dictionary_bits(int index) {
  static std::array<std::once_flag, kDictionaries.size()> once;
  static std::array<DictionaryBits, kDictionaries.size()> cache;
  std::call_once(once[index], [index] {
    const cv::Ptr<cv::aruco::Dictionary> d =
        cv::aruco::getPredefinedDictionary(kDictionaries[index].id);
    DictionaryBits& out = cache[index];
    out.size = d->markerSize;
    out.count = d->bytesList.rows;
    out.bits.reserve(std::size_t(out.count) * out.size * out.size);
    for (int m = 0; m < out.count; ++m) {
      const cv::Mat b = cv::aruco::Dictionary::getBitsFromByteList(d->bytesList.row(m), out.size);
      for (int r = 0; r < out.size; ++r)
        for (int c = 0; c < out.size; ++c) out.bits.push_back(b.at<std::uint8_t>(r, c));
    }
  });
  return cache[index];
}

// OpenCV's CharucoBoard numbers its markers row by row over the white squares, (i + j) odd.
// Rows alternate floor(n/2) and ceil(n/2) white squares, starting with floor on even rows.
int marker_index(int squares_x, int i, int j) {
  const int before_row = (j / 2) * squares_x + (j % 2 == 1 ? squares_x / 2 : 0);
  return before_row + (j % 2 == 0 ? i / 2 : (i + 1) / 2);
}

// check() messages read "board.key: message"; re-raise one at the key's line in the file.
[[noreturn]] void rethrow_check(const YamlReader& r, const std::invalid_argument& e) {
  const std::string m = e.what();
  const auto dot = m.find('.'), colon = m.find(": ");
  if (dot != std::string::npos && colon != std::string::npos && dot < colon)
    r.fail(m.substr(dot + 1, colon - dot - 1), m.substr(colon + 2));
  throw_input(r.file(), "", m);
}

}  // namespace

int aruco_dictionary_id(const std::string& name) {
  const int i = dictionary_index(name);
  if (i < 0) throw std::invalid_argument("unknown ArUco dictionary '" + name + "'");
  return kDictionaries[i].id;
}

void Board::check() const {
  auto bad = [](const char* field, const std::string& msg) {
    throw std::invalid_argument(std::string("board.") + field + ": " + msg);
  };
  if (squares_x < 3) bad("squares_x", "must be >= 3");
  if (squares_y < 3) bad("squares_y", "must be >= 3");
  if (!(square_m > 0 && square_m < 1)) bad("square_m", "must be in (0, 1) m");
  if (!(margin_m >= 0 && margin_m < 1)) bad("margin_m", "must be in [0, 1) m");
  if (!(albedo_white > 0 && albedo_white <= 1)) bad("albedo_white", "must be in (0, 1]");
  if (!(albedo_black >= 0 && albedo_black < albedo_white))
    bad("albedo_black", "must be in [0, albedo_white)");
  if (type == checkerboard) {
    // A square grid of corners could be reported rotated by 90 degrees.
    if (squares_x == squares_y) bad("squares_y", "a checkerboard must not be square");
    if (marker_m != 0) bad("marker_m", "only for charuco boards");
    if (!dictionary.empty()) bad("dictionary", "only for charuco boards");
    return;
  }
  if (!(marker_m > 0 && marker_m < square_m)) bad("marker_m", "must be in (0, square_m)");
  const int d = dictionary_index(dictionary);
  if (d < 0) bad("dictionary", "unknown ArUco dictionary '" + dictionary + "'");
  const int markers = squares_x * squares_y / 2;
  if (markers > dictionary_bits(d).count)
    bad("dictionary", "has " + std::to_string(dictionary_bits(d).count) +
                          " markers, the board needs " + std::to_string(markers));
}

Board load_board(const std::string& yaml_path) {
  const YamlReader r = YamlReader::load_file(yaml_path);
  Board b;
  const std::string type = r.get<std::string>("type");
  if (type == "checkerboard")
    b.type = Board::checkerboard;
  else if (type == "charuco")
    b.type = Board::charuco;
  else
    r.fail("type", "expected 'checkerboard' or 'charuco'");
  b.squares_x = r.get<int>("squares_x");
  b.squares_y = r.get<int>("squares_y");
  b.square_m = r.get<double>("square_m");
  b.margin_m = r.get<double>("margin_m");
  if (b.type == Board::charuco) {
    b.marker_m = r.get<double>("marker_m");
    b.dictionary = r.get<std::string>("dictionary");
  } else {
    for (const char* key : {"marker_m", "dictionary"})
      if (r.has(key)) r.fail(key, "only for charuco boards");
  }
  r.opt("albedo_white", b.albedo_white);
  r.opt("albedo_black", b.albedo_black);
  r.finish();
  try {
    b.check();
  } catch (const std::invalid_argument& e) {
    rethrow_check(r, e);
  }
  return b;
}

std::vector<Eigen::Vector3d> board_corners(const Board& b) {
  std::vector<Eigen::Vector3d> out;
  out.reserve(std::size_t(b.corners_x()) * b.corners_y());
  for (int j = 1; j < b.squares_y; ++j)
    for (int i = 1; i < b.squares_x; ++i) out.emplace_back(i * b.square_m, j * b.square_m, 0.0);
  return out;
}

Eigen::Vector2d board_size_m(const Board& b) {
  return {b.squares_x * b.square_m + 2 * b.margin_m, b.squares_y * b.square_m + 2 * b.margin_m};
}

Eigen::Vector2d board_origin_m(const Board& b) { return {-b.margin_m, -b.margin_m}; }

double board_albedo(const Board& b, const Eigen::Vector2d& p) {
  const double w = b.squares_x * b.square_m, h = b.squares_y * b.square_m;
  const double x = p.x(), y = p.y();
  if (!(x >= -b.margin_m && x <= w + b.margin_m && y >= -b.margin_m && y <= h + b.margin_m))
    return 0.0;
  if (x < 0 || x >= w || y < 0 || y >= h) return b.albedo_white;
  const int i = std::min(int(x / b.square_m), b.squares_x - 1);
  const int j = std::min(int(y / b.square_m), b.squares_y - 1);
  if ((i + j) % 2 == 0) return b.albedo_black;
  if (b.type == Board::checkerboard) return b.albedo_white;
  // Marker centred in the white square, laid out in cells of (bits + 2 border bits).
  const double gap = 0.5 * (b.square_m - b.marker_m);
  const double mx = x - i * b.square_m - gap, my = y - j * b.square_m - gap;
  if (mx < 0 || mx >= b.marker_m || my < 0 || my >= b.marker_m) return b.albedo_white;
  const DictionaryBits& d = dictionary_bits(dictionary_index(b.dictionary));
  const int cells = d.size + 2;
  const int col = std::min(int(mx / b.marker_m * cells), cells - 1);
  const int row = std::min(int(my / b.marker_m * cells), cells - 1);
  if (row == 0 || col == 0 || row == cells - 1 || col == cells - 1) return b.albedo_black;
  return d.white(marker_index(b.squares_x, i, j), row - 1, col - 1) ? b.albedo_white
                                                                    : b.albedo_black;
}

}  // namespace sltwin::calib
