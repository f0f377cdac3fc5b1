# Checkerboard of 9 x 7 squares of 10 mm (8 x 6 = 48 inner corners) with a 10 mm white border,
# 110 x 90 mm in all, for the prototype rig (500 x 500 px, f = 1899 px, a 15 deg field).
# - Size: one camera sees 0.26 z across, so 158 mm at 0.6 m, and the two fields overlap over
#   about 133 mm there (100 mm baseline, axes crossing at 0.8 m). The board spans 70 % of the
#   image width and 57 % of its height at 0.6 m, and fits both images whole from 0.55 m out
#   (0.5 m steeply tilted); a board of 20 mm squares (200 mm) would fit only beyond 0.9 m.
# - Squares: 32 px at 0.6 m and 19 px at 1.0 m (13 px foreshortened at 45 deg), comfortable
#   for cv::findChessboardCornersSB and a sub-pixel window of several pixels.
# - Border: one square wide, the quiet zone findChessboardCornersSB asks for.
# - 9 + 7 is even, so the board looks the same after a half turn; detect_corners numbers it
#   from the corner nearer the image's top-left (see zhang.h).
type: checkerboard
squares_x: 9
squares_y: 7
square_m: 0.010
margin_m: 0.010
