// Argument blocks of the ISA kernels (zncc_kernel.h), shared with the code that calls them.
// Plain structs only: this header is included by every ISA's translation unit and must stay
// free of library includes.
#pragma once

namespace sltwin::recon::kernel {

struct RowArgs {
  const float* L;      // L[x * NT + t], pixel-major (the normalised stack's own row), x in [0, w_pad)
  const float* Lbias;  // [w_pad]: 0 for a valid left pixel, -4 otherwise
  const float* R;      // R[t * RS + r_off + xr]
  int r_off;
  const float* Rbias;  // Rbias[r_off + xr]: 0 valid, -4 invalid or outside the image
  int w_pad;           // multiple of LANES; the caller picks RS >= r_off + w_pad + margin
  int d_min, d_max;
  float* best_s;       // [w_pad]; <= -2 where nothing valid was found
  int* best_d;
  float* col_s;        // col_s[r_off + xr], initialised to -2
  int* col_d;
  // Gross-error detection (seg_px > 0, a multiple of 32): right pixels are split into segments
  // [k seg_px, (k + 1) seg_px); second_s[x] receives the best score of left pixel x outside the
  // segment of its best match and the two beside it. seg_acc and seg_arg: seg_count * LANES *
  // LANES floats and ints of scratch (per segment, the row maxima and where they are).
  int seg_px = 0, seg_count = 0;
  float* seg_acc = nullptr;
  int* seg_arg = nullptr;
  float* second_s = nullptr;  // [w_pad]
};

// The per-pixel pass after the search of one row: score threshold, left-right check and the
// scores at d-1, d, d+1 for the subpixel fit. Status codes per left pixel (kPost*) and the
// three scores where the status is kPostOk; the caller counts and fits.
enum : unsigned char { kPostInvalid, kPostNone, kPostLow, kPostAmbiguous, kPostLr, kPostEdge, kPostOk };
struct PostArgs {
  const float* L;             // left row, pixel-major, stride NT
  const float* R;             // right row, pixel-major, stride NT
  const unsigned char* lok;   // [W] valid left pixels
  const unsigned char* rok;   // [W] valid right pixels
  int W, d_min, d_max, r_off, lr_max;
  float min_score;
  const float* best_s;
  const int* best_d;
  const float* col_s;         // col_s[r_off + xr]
  const int* col_d;
  unsigned char* status;      // [W]
  float* s3;                  // [3 W]: scores at d-1, d, d+1
  // Gross-error detection (null: off): a match whose second peak (RowArgs::second_s) scores
  // above best - margin is kPostAmbiguous.
  const float* second_s = nullptr;
  float margin = 0;
};

// Depth on one row of the raw left grid from the rectified disparity: per raw pixel its
// precomputed top-left rectified neighbour (x0 == outside: none), bilinear fractions and z_num;
// the disparity is interpolated over the finite neighbours (total weight >= 0.5, no jump above
// 1 px among them) and z = z_num / (qa d + qb); 0 where invalid.
struct DepthRowArgs {
  const int *x0, *y0;
  const float *fx, *fy, *znum;
  int n;                   // raw pixels in the row
  const float* disparity;  // W x H, NaN invalid
  int W, H, outside;
  float qa, qb;
  float* out;
};
}  // namespace sltwin::recon::kernel
