// Frequency-set selection for the fringe code (paper Sec. III.A): the projector's highest
// frequency always included, N equally spaced phases per frequency, and the other frequencies
// chosen by exhaustive search for the best ratio of main lobe to side lobe of the code's ZNCC
// over the disparity window of the working range.
//
// With N >= 3 equally spaced phases per frequency, every frequency's N samples sum to zero and
// have the same energy, so the ZNCC of the codes of two scene points whose projection differs
// by d pixels is exactly rho(d) = (1/K) sum_k cos(2 pi f_k d) (f_k in cycles per pixel,
// K frequencies), whatever the phases' origin. The main lobe is rho falling from 1 at d = 0 to
// its first minimum or zero; the side lobe is the largest rho beyond, up to the window. The main lobe's
// height is 1, so the ratio is 1 / side lobe.
#pragma once
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "sltwin/calib/projector.h"

namespace sltwin::calib {

struct PatternSearchOptions {
  int frequencies = 5;                 // K, the highest included
  int phases = 3;                      // N per frequency, equally spaced from 0
  double max_cycles_per_px = 0.040;    // the projector's highest frequency
  double min_cycles_per_px = 0.005;    // lowest candidate
  double grid_cycles_per_px = 0.0005;  // candidate spacing, from the lowest up (below the highest)
  double window_px = 330;              // the code must be unique over this many pixels
  double step_px = 0.25;               // sampling of rho(d)
  // Among sets whose side lobe is within this of the lowest, the one with the highest RMS
  // frequency wins (precision of the disparity goes as 1 / RMS frequency): a code that is
  // unique and sharp.
  double tie_tolerance = 0.02;
  std::int64_t max_sets = 50'000'000;  // refuse larger searches
  void check() const;                  // throws std::invalid_argument naming the field
};

struct PatternSet {
  std::vector<double> cycles_per_px;  // descending, the highest first
  double side_lobe = 0;               // max rho beyond the main lobe, within the window
  double side_lobe_at_px = 0;         // where it is
  double main_lobe_half_width_px = 0; // first minimum (or zero) of rho
  double rms_cycles_per_px = 0;
  double ratio() const { return side_lobe > 0 ? 1.0 / side_lobe : INFINITY; }
};

// rho(d) and its lobes for one set.
PatternSet evaluate_pattern_set(std::vector<double> cycles_per_px, const PatternSearchOptions& o);
double code_zncc(const std::vector<double>& cycles_per_px, double d_px);

// The code's unique window. Beyond its main lobe, rho(d) stays below kUniqueSideLobe up to an
// offset U, where a side lobe reaches it: a disparity window spanning more than U px lets a
// pixel lock onto that lobe. At 0.9 a noise-free alias scores within 0.1 of the true match, the
// reconstruction's default ambiguity margin. Measured on a plane at 1.3 m (rectified pixels):
// the prototype's code (side lobe 0.35 out to 382 px, a repeat at 390 px) reconstructs windows
// of 300 and 359 px without a gross error and 420 px with 7 to 17 %; a two-frequency code with
// side lobes of 0.85 reconstructs a 196 px window without one, and 224 px, which holds its
// repeat, with 41 %.
inline constexpr double kUniqueSideLobe = 0.9;
struct CodeUniqueness {
  double unique_px = INFINITY;         // U (interpolated between samples); infinity: none up to max_px
  double main_lobe_half_width_px = 0;  // rho's first minimum or zero
  double side_lobe = 0;                // the largest rho beyond the main lobe, out to max_px
  double side_lobe_at_px = 0;
};
// weights: frames per frequency (with N >= 3 equally spaced phases each, frequency k carries
// N_k of the code's energy, so rho = sum N_k cos(2 pi f_k d) / sum N_k); empty: equal.
// Sampled every step_px out to max_px.
CodeUniqueness code_uniqueness(const std::vector<double>& cycles_per_px, const std::vector<double>& weights,
                               double max_px, double limit = kUniqueSideLobe, double step_px = 0.25);

struct PatternSearchResult {
  PatternSet best;
  std::vector<PatternSet> top;  // the best few by side lobe (ascending), for reports
  std::int64_t evaluated = 0;   // sets searched
  int candidates = 0;           // candidate frequencies below the highest
};

// Exhaustive over every (K-1)-subset of the candidate grid; deterministic whatever the thread
// count (ties broken by the set's order on the grid). threads: 0 = all.
PatternSearchResult search_patterns(const PatternSearchOptions& o, int top_count = 10, int threads = 0);

// The pattern frames of a set: for each frequency (in the given order) its N phases, the tilt
// from f = separation_per_tilt * tilt / (lambda * fx) at the image centre (fx in px).
std::vector<PatternStep> pattern_steps(const std::vector<double>& cycles_per_px, int phases, const ProjectorParams& p,
                                       double fx_px);
// Frequency (cycles per pixel at the image centre) of a tilt.
double cycles_per_px(const ProjectorParams& p, double tilt_rad, double fx_px);
// A pattern file that load_patterns() reads (written atomically).
void write_patterns(const std::string& path, const std::vector<PatternStep>& steps, const std::string& name,
                    const std::string& description);

}  // namespace sltwin::calib
