#include "sltwin/calib/rig.h"
#include "sltwin/core/limits.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>

#include "sltwin/core/io.h"
#include "sltwin/core/yaml.h"

namespace sltwin::calib {

namespace {
// A check() message reads "section.key: what is wrong". Re-raise it as an InputError whose
// field and line are those of the key in the section being read.
[[noreturn]] void rethrow_check(const YamlReader& s, const std::invalid_argument& e) {
  const std::string m = e.what();
  const auto dot = m.find('.'), colon = m.find(": ");
  if (dot != std::string::npos && colon != std::string::npos && dot < colon) {
    const std::string key = m.substr(dot + 1, colon - dot - 1);
    throw_input(s.file(), s.field(key), m.substr(colon + 2), s.line(key));
  }
  throw_input(s.file(), "", m, s.node().Mark().line + 1);
}
}  // namespace

void SensorParams::check() const {
  auto bad = [](const char* f, const char* m) {
    throw std::invalid_argument(std::string("sensor.") + f + ": " + m);
  };
  // Ranges: docs/limits.md, "Parameter ranges".
  if (!(pitch_um >= 0.5 && pitch_um <= 100)) bad("pitch_um", "must be in [0.5, 100] um");
  if (!(qe > 0 && qe <= 1)) bad("qe", "must be in (0, 1]");
  if (!(full_well_e >= 100 && full_well_e <= 1e7)) bad("full_well_e", "must be in [100, 1e7] e-");
  if (!(read_noise_e >= 0 && read_noise_e <= 1000)) bad("read_noise_e", "must be in [0, 1000] e-");
  if (!(dark_current_e_per_s >= 0 && dark_current_e_per_s <= 1e7)) bad("dark_current_e_per_s", "must be in [0, 1e7] e-/s");
  if (!(gain_dn_per_e >= 1e-4 && gain_dn_per_e <= 100)) bad("gain_dn_per_e", "must be in [1e-4, 100] DN/e-");
  if (bit_depth < 8 || bit_depth > 16) bad("bit_depth", "must be 8..16");
  if (!(black_level_dn >= 0 && black_level_dn < max_dn())) bad("black_level_dn", "out of range");
  if (!(min_exposure_s >= 1e-6 && min_exposure_s <= 1)) bad("min_exposure_s", "must be in [1e-6, 1] s");
  if (!(max_exposure_s >= min_exposure_s && max_exposure_s <= 1)) bad("max_exposure_s", "must be in [min_exposure_s, 1] s");
  if (!(autoexposure_fraction > 0 && autoexposure_fraction <= 1)) bad("autoexposure_fraction", "must be in (0, 1]");
  if (!(autoexposure_percentile > 50 && autoexposure_percentile <= 100)) bad("autoexposure_percentile", "must be in (50, 100]");
  // A fixed exposure is one the camera can take: within the exposure limits the auto-exposure
  // is held to (a 1e9 s exposure would give a 3e7-year capture of saturated frames).
  if (!(fixed_exposure_s == 0 || (fixed_exposure_s >= min_exposure_s && fixed_exposure_s <= max_exposure_s)))
    bad("fixed_exposure_s", ("must be 0 (auto-exposure) or in [min_exposure_s, max_exposure_s] = [" +
                             std::to_string(min_exposure_s) + ", " + std::to_string(max_exposure_s) + "] s")
                                .c_str());
  if (!(rolling_shutter_readout_s >= 0 && rolling_shutter_readout_s <= 0.1))
    bad("rolling_shutter_readout_s", "must be in [0, 0.1] s");
  if (!(prnu_percent >= 0 && prnu_percent <= 20)) bad("prnu_percent", "must be in [0, 20]");
  if (!(dsnu_e >= 0 && dsnu_e <= 0.1 * full_well_e)) bad("dsnu_e", "must be in [0, full_well_e / 10]");
}

void FilterParams::check() const {
  auto bad = [](const char* f, const char* m) {
    throw std::invalid_argument(std::string("filter.") + f + ": " + m);
  };
  if (!(centre_nm > 200 && centre_nm < 2000)) bad("centre_nm", "must be in (200, 2000)");
  if (!(fwhm_nm > 0 && fwhm_nm <= 100)) bad("fwhm_nm", "must be in (0, 100]");
  if (!(n_eff >= 1 && n_eff <= 4)) bad("n_eff", "must be in [1, 4]");
  if (!(peak_transmission > 0 && peak_transmission <= 1)) bad("peak_transmission", "must be in (0, 1]");
  if (order < 1 || order > 20) bad("order", "must be 1..20");
  if (!(blocking_od >= 1 && blocking_od <= 10)) bad("blocking_od", "must be in [1, 10]");
  // The floor must sit below half the peak, or the FWHM would no longer be the one set.
  if (!(std::pow(10.0, -blocking_od) < 0.5 * peak_transmission))
    bad("blocking_od", "the out-of-band floor 10^-OD must be below half of peak_transmission");
}

void LaserParams::check() const {
  auto bad = [](const char* f, const char* m) {
    throw std::invalid_argument(std::string("laser.") + f + ": " + m);
  };
  if (!(std::fabs(wavelength_drift_nm) <= 50)) bad("wavelength_drift_nm", "must be in [-50, 50]");
  if (!(coherence_length_m >= 1e-4 && coherence_length_m <= 1e6)) bad("coherence_length_m", "must be in [1e-4, 1e6] m");
}

void read_sensor(const YamlReader& s, SensorParams& o) {
  s.opt("pitch_um", o.pitch_um);
  s.opt("qe", o.qe);
  s.opt("full_well_e", o.full_well_e);
  s.opt("read_noise_e", o.read_noise_e);
  s.opt("dark_current_e_per_s", o.dark_current_e_per_s);
  s.opt("gain_dn_per_e", o.gain_dn_per_e);
  s.opt("black_level_dn", o.black_level_dn);
  s.opt("bit_depth", o.bit_depth);
  s.opt("shot_noise", o.shot_noise);
  s.opt("read_noise", o.read_noise);
  s.opt("min_exposure_s", o.min_exposure_s);
  s.opt("max_exposure_s", o.max_exposure_s);
  s.opt("autoexposure_fraction", o.autoexposure_fraction);
  s.opt("autoexposure_percentile", o.autoexposure_percentile);
  s.opt("fixed_exposure_s", o.fixed_exposure_s);
  s.opt("rolling_shutter_readout_s", o.rolling_shutter_readout_s);
  s.opt("prnu_percent", o.prnu_percent);
  s.opt("dsnu_e", o.dsnu_e);
  s.finish();
  try {
    o.check();
  } catch (const std::invalid_argument& e) {
    rethrow_check(s, e);
  }
}

void read_filter(const YamlReader& s, FilterParams& o) {
  s.opt("centre_nm", o.centre_nm);
  s.opt("fwhm_nm", o.fwhm_nm);
  s.opt("n_eff", o.n_eff);
  s.opt("peak_transmission", o.peak_transmission);
  std::string shape;
  if (s.opt("shape", shape)) {
    if (shape == "butterworth") o.shape = FilterShape::butterworth;
    else if (shape == "super_gaussian") o.shape = FilterShape::super_gaussian;
    else s.fail("shape", "expected 'butterworth' or 'super_gaussian'");
  }
  s.opt("order", o.order);
  s.opt("blocking_od", o.blocking_od);
  s.finish();
  try {
    o.check();
  } catch (const std::invalid_argument& e) {
    rethrow_check(s, e);
  }
}

void read_lens_options(const YamlReader& lens, RigDefinition& rig) {
  lens.opt("telecentric", rig.telecentric);
  lens.opt("focus_distance_m", rig.focus_distance_m);
  if (!(rig.focus_distance_m == 0 || (rig.focus_distance_m >= 0.05 && rig.focus_distance_m <= 1000)))
    lens.fail("focus_distance_m", "must be 0 (all in focus) or in [0.05, 1000] m");
}

void read_laser(const YamlReader& s, LaserParams& o) {
  s.opt("wavelength_drift_nm", o.wavelength_drift_nm);
  s.opt("coherence_length_m", o.coherence_length_m);
  s.finish();
  try {
    o.check();
  } catch (const std::invalid_argument& e) {
    rethrow_check(s, e);
  }
}

void read_projector(const YamlReader& s, ProjectorParams& o) {
  double nm = o.wavelength_m * 1e9;
  if (s.opt("wavelength_nm", nm)) o.wavelength_m = nm * 1e-9;
  s.opt("power_w", o.power_w);
  s.opt("efficiency", o.efficiency);
  s.opt("beam_half_angle_deg", o.beam_half_angle_deg);
  s.opt("visibility", o.visibility);
  double mm = o.separation_per_tilt_m * 1e3;
  if (s.opt("separation_per_tilt_mm", mm)) o.separation_per_tilt_m = mm * 1e-3;
  s.opt("max_tilt_mrad", o.max_tilt_mrad);
  s.opt("tilt_jitter_urad", o.tilt_jitter_urad);
  s.opt("piston_jitter_nm", o.piston_jitter_nm);
  s.opt("tilt_drift_urad_per_s", o.tilt_drift_urad_per_s);
  s.opt("piston_drift_nm_per_s", o.piston_drift_nm_per_s);
  std::string pf;
  if (s.has("patterns") && s.node()["patterns"].IsMap()) {
    // Inline: the pattern file's content as YAML, {frames: [{tilt_mrad, phase_deg}, ...]}.
    const YamlReader pr = s.child("patterns");
    std::string unused;
    pr.opt("name", unused);
    pr.opt("description", unused);
    o.patterns.clear();
    if (pr.node()["frames"] && pr.node()["frames"].IsSequence())
      if (const std::string p = limits::frame_count_problem(double(pr.node()["frames"].size())); !p.empty())
        pr.fail("frames", p);
    for (const YamlReader& f : pr.seq("frames")) {
      const double tilt = f.get<double>("tilt_mrad"), phase = f.get<double>("phase_deg");
      f.finish();
      if (!(tilt > 0 && tilt <= o.max_tilt_mrad + 1e-9))
        f.fail("tilt_mrad", "must be in (0, " + std::to_string(o.max_tilt_mrad) + "] mrad");
      if (!std::isfinite(phase)) f.fail("phase_deg", "must be finite");
      o.patterns.push_back({tilt * 1e-3, phase * M_PI / 180.0});
    }
    pr.finish();
    if (o.patterns.size() < 3) pr.fail("frames", "at least 3 frames are needed");
    o.patterns_file = "<inline in " + s.file() + ">";
  } else if (s.opt("patterns", pf)) {
    o.patterns_file = resolve_relative(s.file(), pf).string();
    o.patterns = load_patterns(o.patterns_file, o.max_tilt_mrad);
  }
  s.finish();
  try {
    o.check();
  } catch (const std::invalid_argument& e) {
    rethrow_check(s, e);
  }
  // Beyond ProjectorParams::check: the ranges where the radiometry stays finite and the mirror
  // physical (docs/limits.md, "Parameter ranges").
  if (!(o.power_w <= 100)) s.fail("power_w", "must be in (0, 100] W (the paper's laser has 0.8 W)");
  if (!(o.beam_half_angle_deg >= 0.5)) s.fail("beam_half_angle_deg", "must be in [0.5, 60) deg");
  if (!(o.separation_per_tilt_m <= 0.1)) s.fail("separation_per_tilt_mm", "must be in (0, 100] mm");
  if (!(o.max_tilt_mrad > 0 && o.max_tilt_mrad <= 200)) s.fail("max_tilt_mrad", "must be in (0, 200] mrad");
}

std::string lens_model_problem(const CameraIntrinsics& c, bool* in_distortion) {
  if (in_distortion) *in_distortion = false;
  auto num = [](double v) {
    char b[32];
    std::snprintf(b, sizeof b, "%.4g", v);
    return std::string(b);
  };
  if (!(c.fx >= 1 && c.fx <= 1e7 && c.fy >= 1 && c.fy <= 1e7)) return "focal lengths must be in [1, 1e7] px";
  if (!(c.fx / c.fy >= 0.5 && c.fx / c.fy <= 2)) return "the pixel aspect ratio fx / fy must be in [0.5, 2]";
  if (!(c.cx >= -c.width && c.cx <= 2.0 * c.width && c.cy >= -c.height && c.cy <= 2.0 * c.height))
    return "the principal point must lie within one image size of the image";
  if (in_distortion) *in_distortion = true;
  for (double d : c.dist)
    if (!std::isfinite(d)) return "the distortion coefficients must be finite";
  // The distorted normalised radius of the farthest image corner (pixel edges).
  double rc = 0;
  for (double u : {-0.5, c.width - 0.5})
    for (double v : {-0.5, c.height - 0.5}) rc = std::max(rc, std::hypot((u - c.cx) / c.fx, (v - c.cy) / c.fy));
  const double k1 = c.dist[0], k2 = c.dist[1], p1 = c.dist[2], p2 = c.dist[3], k3 = c.dist[4];
  // Walk the undistorted radius out from the centre until the model reaches the corner: the
  // radial map r (1 + k1 r^2 + k2 r^4 + k3 r^6) must rise all the way (else two radii share a
  // pixel and undistortion is ambiguous) and arrive between rc / 4 and 4 rc.
  constexpr int kSteps = 4000;
  const double h = 4 * rc / kSteps;
  double ru = -1;
  for (int i = 1; i <= kSteps; ++i) {
    const double r = i * h, r2 = r * r;
    const double slope = 1 + r2 * (3 * k1 + r2 * (5 * k2 + r2 * 7 * k3));
    const double g = r * (1 + r2 * (k1 + r2 * (k2 + r2 * k3)));
    if (!(slope > 0))
      return "the radial distortion (k1 k2 k3 = " + num(k1) + " " + num(k2) + " " + num(k3) +
             ") folds back at the normalised radius " + num(r) + ", inside the image (its corner is at " + num(rc) +
             "): the model must be monotonic over the image (docs/limits.md)";
    if (g >= rc) {
      ru = r;
      break;
    }
  }
  if (ru < 0 || ru < 0.25 * rc)
    return "the radial distortion (k1 k2 k3 = " + num(k1) + " " + num(k2) + " " + num(k3) +
           ") scales the image corner's radius by more than a factor of 4 (docs/limits.md)";
  if (!(3 * (std::abs(p1) + std::abs(p2)) * ru <= 0.1))
    return "the tangential distortion (p1 p2 = " + num(p1) + " " + num(p2) +
           ") moves the image corner by more than 10 % of its radius (docs/limits.md)";
  return "";
}

namespace {
CameraIntrinsics read_camera(const YamlReader& s, int w, int h, double f_nominal) {
  CameraIntrinsics c;
  c.width = w;
  c.height = h;
  double scale = 1.0;
  s.opt("focal_scale", scale);
  if (!(scale > 0.5 && scale < 2)) s.fail("focal_scale", "must be in (0.5, 2)");
  Eigen::Vector2d off(0, 0);
  if (s.has("principal_offset_px")) off = s.vec2("principal_offset_px");
  if (!(std::abs(off.x()) <= 0.5 * w && std::abs(off.y()) <= 0.5 * h))
    s.fail("principal_offset_px", "must keep the principal point inside the image (|offset| <= half the image size)");
  c.fx = c.fy = f_nominal * scale;
  // Pixel centres at integers: the optical centre of a perfect sensor is at (w-1)/2.
  c.cx = 0.5 * (w - 1) + off.x();
  c.cy = 0.5 * (h - 1) + off.y();
  if (s.has("distortion")) {
    const auto d = s.get<std::vector<double>>("distortion");
    if (d.size() != 5) s.fail("distortion", "expected [k1, k2, p1, p2, k3]");
    for (int i = 0; i < 5; ++i) c.dist[i] = d[i];
  }
  bool in_distortion = false;
  if (const std::string p = lens_model_problem(c, &in_distortion); !p.empty())
    s.fail(in_distortion ? "distortion" : "focal_scale", p);
  s.finish();
  return c;
}
}  // namespace

namespace {
RigDefinition load_rig_from(const YamlReader& r, const std::string& path);

// Merges `over` into `base` key by key (maps recursively; anything else replaces).
void merge_into(YAML::Node base, const YAML::Node& over, const std::string& prefix, const std::string& origin) {
  for (const auto& kv : over) {
    if (!kv.first.IsScalar())
      throw_input(origin, prefix.empty() ? "?" : prefix + ".?", "a key must be a plain name, not a list or map");
    const std::string k = kv.first.as<std::string>();
    const std::string dotted = prefix.empty() ? k : prefix + "." + k;
    if (!base[k]) {
      // Unknown to the camera definition: finish() names it, from the merged node.
      base[k] = YAML::Clone(kv.second);
    } else if (kv.second.IsMap()) {
      if (!base[k].IsMap()) throw_input(origin, dotted, "the camera definition's key is not a map");
      merge_into(base[k], kv.second, dotted, origin);
    } else {
      base[k] = YAML::Clone(kv.second);
    }
  }
}
}  // namespace

RigDefinition load_rig(const std::string& path) { return load_rig_from(YamlReader::load_file(path), path); }

RigDefinition load_rig(const std::string& path, const YAML::Node& overrides, const std::string& origin_file,
                       const std::string& origin_field) {
  if (!overrides || overrides.IsNull()) return load_rig(path);
  if (!overrides.IsMap()) throw_input(origin_file, origin_field, "expected a map shaped like the camera definition");
  const YamlReader r = YamlReader::load_file(path);
  YAML::Node merged = YAML::Clone(r.node());
  merge_into(merged, overrides, origin_field, origin_file);
  try {
    return load_rig_from(YamlReader(merged, path, ""), path);
  } catch (const InputError& e) {
    throw_input(origin_file, origin_field + "." + e.field(),
                std::string("the camera definition with these overrides is invalid: ") + e.what());
  }
}

namespace {
RigDefinition load_rig_from(const YamlReader& r, const std::string& path) {
  RigDefinition rig;
  rig.file = path;
  rig.name = r.get<std::string>("name");
  const Eigen::Vector2d size = r.vec2("image_size");
  if (const std::string p = limits::image_size_problem(size.x(), size.y()); !p.empty()) r.fail("image_size", p);
  const int w = int(size.x()), h = int(size.y());
  if (w < 16 || h < 16) r.fail("image_size", "expected two integers >= 16");
  const YamlReader lens = r.child("lens");
  const double fov_deg = lens.get<double>("fov_deg");
  if (!(fov_deg > 1 && fov_deg < 120)) lens.fail("fov_deg", "must be in (1, 120)");
  rig.f_number = lens.get<double>("f_number");
  if (!(rig.f_number >= 1 && rig.f_number <= 64)) lens.fail("f_number", "must be in [1, 64]");
  rig.transmission = lens.get<double>("transmission");
  if (!(rig.transmission > 0 && rig.transmission <= 1)) lens.fail("transmission", "must be in (0, 1]");
  read_lens_options(lens, rig);
  lens.finish();
  // Optional sections; absent, the defaults of FilterParams and LaserParams apply.
  if (auto sec = r.opt_child("filter")) read_filter(*sec, rig.filter);
  if (auto sec = r.opt_child("laser")) read_laser(*sec, rig.laser);
  // lens.transmission includes the filter's peak, so the lens alone is the ratio of the two.
  if (!(rig.transmission <= rig.filter.peak_transmission * (1 + 1e-12)))
    lens.fail("transmission", "includes the filter's peak, so must be <= filter.peak_transmission");
  // The field of view spans the full sensor width, from pixel edge to pixel edge.
  const double f_nominal = 0.5 * w / std::tan(0.5 * fov_deg * M_PI / 180.0);
  const YamlReader cams = r.child("cameras");
  rig.left = read_camera(cams.child("left"), w, h, f_nominal);
  rig.right = read_camera(cams.child("right"), w, h, f_nominal);
  cams.finish();

  const YamlReader g = r.child("geometry");
  rig.baseline_m = g.get<double>("baseline_m");
  rig.convergence_m = g.get<double>("convergence_m");
  if (!(rig.baseline_m >= kMinBaselineM && rig.baseline_m <= kMaxBaselineM))
    g.fail("baseline_m", "must be in [0.001, 10] m");
  if (!(rig.convergence_m >= 0.05 && rig.convergence_m <= 1e4)) g.fail("convergence_m", "must be in [0.05, 10000] m");
  Eigen::Vector3d right_rot_err(0, 0, 0);
  if (g.has("right_rotation_error_mrad")) right_rot_err = g.vec3("right_rotation_error_mrad");
  if (!(right_rot_err.cwiseAbs().maxCoeff() <= 100))
    g.fail("right_rotation_error_mrad", "each angle must be in [-100, 100] mrad (a mounting error)");
  g.finish();
  // Both cameras toe in so their axes cross at convergence_m on the bisector.
  const double toe = std::atan2(0.5 * rig.baseline_m, rig.convergence_m);
  rig.device_from_left = Pose::Identity();
  rig.device_from_left.translation() = Eigen::Vector3d(-0.5 * rig.baseline_m, 0, 0);
  rig.device_from_left.linear() = Eigen::AngleAxisd(toe, Eigen::Vector3d::UnitY()).toRotationMatrix();
  rig.device_from_right = Pose::Identity();
  rig.device_from_right.translation() = Eigen::Vector3d(0.5 * rig.baseline_m, 0, 0);
  rig.device_from_right.linear() =
      Eigen::AngleAxisd(-toe, Eigen::Vector3d::UnitY()).toRotationMatrix() *
      rotation_from_deg(right_rot_err * (1e-3 * 180.0 / M_PI));

  read_sensor(r.child("sensor"), rig.sensor);
  read_projector(r.child("projector"), rig.projector);
  if (rig.projector.patterns.empty()) r.fail("projector", "a 'patterns' file is required");
  const Eigen::Vector2d wr = r.vec2("working_range_m");
  rig.z_min_m = wr.x();
  rig.z_max_m = wr.y();
  if (!(wr.x() >= 1e-3 && wr.y() > wr.x() && wr.y() <= 1e4))
    r.fail("working_range_m", "expected [near, far] with 0.001 <= near < far <= 10000 m");
  r.finish();
  return rig;
}
}  // namespace

}  // namespace sltwin::calib
