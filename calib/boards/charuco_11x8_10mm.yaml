# ChArUco board of 11 x 8 squares of 10 mm (10 x 7 = 70 corners, 44 markers) with a 3 mm white
# border, 116 x 86 mm in all, for the prototype rig (500 x 500 px, f = 1899 px, 15 deg field).
# - Size: at 0.6 m one camera sees 158 mm across and the pair overlaps over about 133 mm, so
#   the board spans 73 % of the image width there and fits both images whole from 0.6 m out
#   (0.55 m tilted). Unlike a checkerboard it also serves partly out of view.
# - Markers: DICT_4X4_50 (fewest bits, so the largest cells; 50 >= 44 markers), 6.5 mm with one
#   border bit, 6 cells of 1.08 mm: 3.4 px at 0.6 m and 2.6 px at 0.8 m. They decode reliably
#   out to about 0.85 m.
# - Marker to square ratio 0.65: the 1.75 mm white gap around each marker (5.5 px at 0.6 m)
#   bounds the window that refines each chessboard corner; a larger marker decodes farther
#   but shrinks the window and costs corner accuracy.
type: charuco
squares_x: 11
squares_y: 8
square_m: 0.010
marker_m: 0.0065
dictionary: DICT_4X4_50
margin_m: 0.003
