// Calibration boards: a plain checkerboard or a ChArUco board, their corner object points and
// their printed reflectance, so that the same description drives both the renderer and the
// detector.
//
// Board frame: origin at the outer corner of the pattern's first square (the top-left of the
// print, not of the white margin), x along squares_x, y along squares_y, both on the printed
// face, and z = x cross y pointing into the board. The printed face is seen from -z, so a
// camera_from_board rotation near identity faces the camera with x right and y down, as in
// the image. Square (i, j) covers [i, i+1] x [j, j+1] square_m; square (0, 0) is black, as in
// OpenCV's CharucoBoard. The white margin extends margin_m beyond the pattern on every side.
#pragma once
#include <Eigen/Core>
#include <string>
#include <vector>

namespace sltwin::calib {

struct Board {
  enum Type { checkerboard, charuco };
  Type type = checkerboard;
  int squares_x = 0, squares_y = 0;
  double square_m = 0;
  double marker_m = 0;     // ChArUco only: side of each ArUco marker, centred in a white square
  std::string dictionary;  // ChArUco only: an OpenCV predefined dictionary, e.g. "DICT_5X5_100"
  double margin_m = 0;     // white border around the pattern
  double albedo_white = 0.8, albedo_black = 0.04;

  int corners_x() const { return squares_x - 1; }
  int corners_y() const { return squares_y - 1; }
  // Throws std::invalid_argument "board.<field>: what is wrong".
  void check() const;
};

// Reads a board file (type, squares_x, squares_y, square_m, [marker_m, dictionary], margin_m,
// [albedo_white, albedo_black]). Errors are InputErrors naming the file and field.
Board load_board(const std::string& yaml_path);

// Inner-corner object points in the board frame (z = 0). Checkerboard: the order of
// cv::findChessboardCornersSB with pattern size (corners_x, corners_y), row-major from the
// corner at (square_m, square_m). ChArUco: indexed by charuco corner id (the same grid order).
std::vector<Eigen::Vector3d> board_corners(const Board& board);

// The physical board, margin included, spans [origin, origin + size] in the board frame.
Eigen::Vector2d board_size_m(const Board& board);
Eigen::Vector2d board_origin_m(const Board& board);  // (-margin_m, -margin_m)

// Reflectance at a board-frame point (x, y): black and white squares, ArUco markers (one
// black border bit, as OpenCV draws and detects them), the white margin, and 0 off the board.
// The board must pass check(). Thread-safe; a dictionary's bit matrices are decoded once.
double board_albedo(const Board& board, const Eigen::Vector2d& xy_m);

// The cv::aruco::PREDEFINED_DICTIONARY_NAME value of a dictionary name ("DICT_4X4_50" ...);
// throws std::invalid_argument for an unknown name.
int aruco_dictionary_id(const std::string& name);

}  // namespace sltwin::calib
