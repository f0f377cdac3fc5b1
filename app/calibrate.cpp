#include "calibrate.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>

#include "sltwin/calib/compare.h"
#include "sltwin/calib/zhang.h"
#include "sltwin/core/error.h"
#include "sltwin/core/io.h"
#include "sltwin/recon/recon.h"
#ifdef SLTWIN_HAVE_SIM
#include "sltwin/scenes/scene.h"
#include "sltwin/sim/calib_targets.h"
#endif

namespace fs = std::filesystem;

namespace sltwin::app {

namespace {

// Pairs left/NAME.png with right/NAME.png; every image must have one size.
std::vector<calib::ViewPair> load_pairs(const fs::path& dir) {
  const fs::path l = dir / "left", r = dir / "right";
  for (const fs::path& d : {l, r})
    if (!path_is_directory(d))
      throw InputError(dir.string(), "IMAGES_DIR", "expected sub-directories left/ and right/ with PNG images; " +
                                                       d.string() + " is missing");
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(l))
    if (e.path().extension() == ".png") names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  if (names.empty()) throw InputError(l.string(), "IMAGES_DIR", "no .png images in left/");
  std::vector<calib::ViewPair> views;
  int w = -1, h = -1;
  std::string first;
  for (const auto& n : names) {
    if (!path_exists(r / n)) throw InputError((r / n).string(), "IMAGES_DIR", "right image missing for left/" + n);
    calib::ViewPair v;
    v.name = fs::path(n).stem().string();
    v.left = read_png16(l / n);
    v.right = read_png16(r / n);
    for (const auto& [img, p] : {std::pair{&v.left, l / n}, std::pair{&v.right, r / n}}) {
      if (w < 0) {
        w = img->width;
        h = img->height;
        first = p.string();
      }
      if (img->width != w || img->height != h)
        throw InputError(p.string(), "image_size", "image is " + std::to_string(img->width) + "x" +
                                                       std::to_string(img->height) + ", but " + first + " is " +
                                                       std::to_string(w) + "x" + std::to_string(h));
    }
    views.push_back(std::move(v));
  }
  return views;
}

nlohmann::json camera_json(const calib::CameraIntrinsics& c) {
  return {{"fx", c.fx}, {"fy", c.fy}, {"cx", c.cx}, {"cy", c.cy},
          {"dist_k1_k2_p1_p2_k3", {c.dist[0], c.dist[1], c.dist[2], c.dist[3], c.dist[4]}}};
}

nlohmann::json std_json(const calib::CameraReport& c) {
  const char* names[9] = {"fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"};
  nlohmann::json j;
  for (int i = 0; i < 9; ++i) j[names[i]] = c.std_dev[i];
  return j;
}

#ifdef SLTWIN_HAVE_SIM
// The planes' depths: those of the prototype's range that lie in the rig's working range, or
// four spread over it.
std::vector<double> trueness_depths(double near, double far) {
  std::vector<double> z;
  for (double d : {0.45, 0.6, 0.9, 1.3})
    if (d >= near && d <= far) z.push_back(d);
  if (z.size() >= 2) return z;
  z.clear();
  for (int i = 0; i < 4; ++i) z.push_back(near * std::pow(far / near, (0.1 + 0.8 * i / 3.0)));
  return z;
}

// Trueness through the whole hardware path: a white plane facing the left camera at each depth
// is rendered with the rig's noise, reconstructed with the estimated and with the true
// calibration over the rig's own working range (a wider one may exceed its pattern code's
// unique window), and the mean relative depth error over the pixels with one true depth reported.
nlohmann::json plane_trueness_via_recon(const calib::RigDefinition& rig, const calib::StereoCalibration& est,
                                        std::uint64_t seed, int threads) {
  const calib::StereoCalibration tru = calib::calibration_from_rig(rig);
  nlohmann::json out = nlohmann::json::array();
  recon::ReconOptions ro;
  ro.z_min_m = rig.z_min_m;
  ro.z_max_m = rig.z_max_m;
  ro.range_file = rig.file;
  ro.range_field = "working_range_m";
  ro.threads = threads;
  for (double z : trueness_depths(rig.z_min_m, rig.z_max_m)) {
    scenes::Scene s;
    s.file = "<trueness plane>";
    s.seed = seed;
    s.rig = rig;
    s.rig.z_min_m = ro.z_min_m;
    s.rig.z_max_m = ro.z_max_m;
    s.materials = {materials::find_material("white_plastic", {materials::library_dir()}, "<trueness plane>", "material", -1)};
    scenes::SceneObject o;
    o.name = "plane";
    o.type = "plane";
    o.id = 1;
    o.material = "white_plastic";
    o.material_id = 1;
    o.mesh = mesh::make_plane(2.0, 2.0);
    o.world_from_object = s.world_from_left() * Pose(Eigen::Translation3d(0, 0, z));
    o.motion = Trajectory::fixed(o.world_from_object);
    s.objects = {o};
    sim::RenderOptions rop;
    rop.threads = threads;
    rop.progress = false;
    sim::RenderResult r = sim::render(s, rop);
    const Stack st = sim::take_stack(r);
    nlohmann::json row = {{"z_m", z}};
    for (const auto& [name, cal] : {std::pair{"estimated", &est}, std::pair{"true", &tru}}) {
      const recon::ReconResult rr = recon::reconstruct(st, *cal, ro);
      double sum = 0;
      long n = 0;
      for (std::size_t i = 0; i < rr.depth.size(); ++i)
        if (rr.depth.data[i] > 0 && r.truth[0].valid.data[i]) {
          sum += (rr.depth.data[i] - r.truth[0].depth.data[i]) / r.truth[0].depth.data[i];
          ++n;
        }
      row[std::string(name) + "_calibration"] = {{"bias_percent", n ? 100 * sum / n : 0.0}, {"pixels", n}};
    }
    out.push_back(row);
  }
  return out;
}
#endif

nlohmann::json nan_null(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); }

}  // namespace

CalibrateResult run_calibrate(const CalibrateArgs& a) {
  if (a.board.empty()) throw InputError("<options>", "board", "give --board BOARD.yaml");
  if (a.out.empty()) throw InputError("<options>", "out", "give --out calib.yaml");
  const bool render = !a.render_rig.empty() || a.rig;
  if (!a.images.empty() == render)
    throw InputError("<options>", "IMAGES_DIR", "give either IMAGES_DIR or --render RIG.yaml");
  if (a.views < 5 || a.views > 500) throw InputError("<options>", "views", "must be 5..500");
  auto board = std::make_shared<calib::Board>(calib::load_board(a.board));
  const fs::path out = fs::absolute(a.out);
  const fs::path out_dir = out.parent_path();
  // All three outputs are checked before any work (core/output.h).
  if (out.filename() == "calib_report.json") throw InputError(a.out, "--out", "calib_report.json is the report's name: name the calibration otherwise");
  const std::vector<fs::path> inputs = {a.images, a.board, a.render_rig, a.truth};
  check_output(a.out, output_kinds::calibration(), inputs);
  check_output(out_dir / "calib_report.json", output_kinds::calib_report(), inputs, "--out (calib_report.json beside it)");
  if (render) check_output(out_dir / "calib_images", output_kinds::calib_images(), inputs, "--out (calib_images/ beside it)");
  CalibrateResult res;
  nlohmann::json rep;
  rep["board"] = fs::absolute(a.board).string();
  fs::path images = a.images;
  if (!a.truth.empty()) res.truth = calib::read_calibration(a.truth);
  std::optional<calib::RigDefinition> rendered_rig;
  if (render) {
#ifdef SLTWIN_HAVE_SIM
    rendered_rig = a.rig ? *a.rig : calib::load_rig(a.render_rig);
    const calib::RigDefinition& rig = *rendered_rig;
    const calib::StereoCalibration truth = calib::calibration_from_rig(rig);
    if (!res.truth) res.truth = truth;
    // The trueness planes are reconstructed over the rig's working range: it must fit the
    // engine and the rig's pattern code before anything is rendered.
    {
      std::vector<double> code;
      for (const calib::PatternStep& st : rig.projector.patterns) code.push_back(rig.projector.frequency_cycles_per_rad(st.tilt_rad));
      recon::check_scene_window(truth, rig.z_min_m, rig.z_max_m, rig.file.empty() ? a.render_rig : rig.file, "working_range_m",
                                code);
    }
    calib::PoseSetOptions po;
    po.count = a.views;
    po.seed = a.seed;
    po.max_tilt_deg = a.max_tilt_deg;
    if (!a.range.empty()) {
      if (a.range.size() != 2 || !(a.range[0] > 0 && a.range[1] > a.range[0]))
        throw InputError("<options>", "range", "expected NEAR FAR in metres, NEAR < FAR");
      po.z_min_m = a.range[0];
      po.z_max_m = a.range[1];
    }
    std::vector<Pose> poses;
    try {
      poses = calib::calibration_poses(truth, *board, po);
    } catch (const std::invalid_argument& e) {
      throw InputError(a.board, "poses", e.what());
    }
    sim::RenderOptions ro;
    ro.threads = a.threads;
    const sim::CalibrationCapture cap = sim::render_calibration_views(rig, board, poses, a.seed, ro);
    // The images go through the same loader as real ones.
    fs::create_directories(out_dir);
    images = out_dir / "calib_images";
    OutputDir img(images, output_kinds::calib_images());
    fs::create_directories(img / "left");
    fs::create_directories(img / "right");
    nlohmann::json pj = nlohmann::json::array();
    for (std::size_t i = 0; i < cap.views.size(); ++i) {
      write_png16(img / ("left/" + cap.views[i].name + ".png"), cap.views[i].left);
      write_png16(img / ("right/" + cap.views[i].name + ".png"), cap.views[i].right);
      pj.push_back({{"name", cap.views[i].name}, {"left_from_board", pose_to_json(poses[i])},
                    {"exposure_s", cap.exposures_s[i]}});
    }
    const std::string rig_name = a.rig ? rig.name : fs::absolute(a.render_rig).string();
    write_json(img / "poses.json", {{"views", pj}, {"rig", rig_name}, {"seed", a.seed}});
    calib::write_calibration(img / "truth_calib.yaml", truth);
    img.commit();
    rep["rendered"] = {{"rig", rig_name}, {"views", a.views}, {"seed", a.seed},
                       {"board_depth_range_m", {po.z_min_m, po.z_max_m}}, {"max_tilt_deg", po.max_tilt_deg},
                       {"images", images.string()},
                       {"illumination", "flood: the projector with fringe visibility 0, no speckle"}};
#else
    throw InputError("<options>", "render", "built without the simulator: calibrate from IMAGES_DIR");
#endif
  }
  const std::vector<calib::ViewPair> pairs = load_pairs(images);
  rep["images"] = fs::absolute(images).string();
  calib::CalibrateOptions co;
  co.zero_k3 = a.zero_k3;
  co.zero_tangential = a.zero_tangential;
  std::vector<calib::DetectionPair> det;
  for (const auto& v : pairs) det.push_back({v.name, calib::detect_corners(v.left, *board), calib::detect_corners(v.right, *board)});
  const int W = pairs[0].left.width, H = pairs[0].left.height;
  const calib::CalibrationReport cr = calib::calibrate_stereo(det, *board, W, H, co);
  res.calibration = cr.calibration;
  rep["image_size"] = {W, H};
  rep["views_total"] = int(pairs.size());
  rep["views_used"] = cr.views_used();
  rep["rms_px"] = {{"left", cr.left.rms_px}, {"right", cr.right.rms_px}, {"stereo", cr.stereo_rms_px}};
  rep["std_dev"] = {{"left", std_json(cr.left)}, {"right", std_json(cr.right)}};
  nlohmann::json views = nlohmann::json::array(), rejected = nlohmann::json::array();
  for (const auto& v : cr.views) {
    views.push_back({{"name", v.name}, {"used", v.used}, {"rms_left_px", nan_null(v.rms_left_px)},
                     {"rms_right_px", nan_null(v.rms_right_px)}, {"stereo_rms_left_px", nan_null(v.stereo_rms_left_px)},
                     {"stereo_rms_right_px", nan_null(v.stereo_rms_right_px)}, {"reason", v.reason}});
    if (!v.used) rejected.push_back({{"name", v.name}, {"reason", v.reason}});
  }
  rep["per_view"] = views;
  rep["rejected"] = rejected;
  const auto& c = cr.calibration;
  rep["calibration"] = {{"left", camera_json(c.left)}, {"right", camera_json(c.right)},
                        {"baseline_m", c.T.norm()}, {"T_m", {c.T.x(), c.T.y(), c.T.z()}}};
  // Cross-validation (mrcal style): two solves from the even and the odd views, and how far
  // their projections differ over the image at 0.8 m.
  {
    std::vector<calib::DetectionPair> even, odd;
    for (std::size_t i = 0; i < det.size(); ++i) (i % 2 ? odd : even).push_back(det[i]);
    try {
      const auto ca = calib::calibrate_stereo(even, *board, W, H, co);
      const auto cb = calib::calibrate_stereo(odd, *board, W, H, co);
      const calib::CrossValidation x = calib::projection_difference(ca.calibration, cb.calibration, 0.8);
      rep["cross_validation"] = {{"views", {even.size(), odd.size()}}, {"depth_m", 0.8},
                                 {"left_rms_px", x.left_rms_px}, {"left_max_px", x.left_max_px},
                                 {"right_rms_px", x.right_rms_px}, {"right_max_px", x.right_max_px},
                                 {"left_rotation_aligned_rms_px", x.left_aligned_rms_px},
                                 {"right_rotation_aligned_rms_px", x.right_aligned_rms_px}};
    } catch (const InputError& e) {
      rep["cross_validation"] = {{"skipped", e.what()}};
    }
  }
  if (res.truth) rep["truth_comparison"] = calib::to_json(calib::compare_calibrations(c, *res.truth));
#ifdef SLTWIN_HAVE_SIM
  if (rendered_rig) {
    rep["truth_comparison"]["trueness_via_recon"] = plane_trueness_via_recon(*rendered_rig, c, a.seed, a.threads);
    rep["truth_comparison"]["trueness_via_recon_range_m"] = {rendered_rig->z_min_m, rendered_rig->z_max_m};
    rep["truth_comparison"]["trueness_via_recon_note"] =
        "white plane facing the left camera, rendered with the rig's noise (no speckle), reconstructed with the "
        "estimated and with the true calibration over the rig's working range (trueness_via_recon_range_m, which sets "
        "the disparity window); bias = mean (z_rec - z_true) / z_true over pixels with one true depth";
  }
#endif
  rep["written_by"] = written_by("calibrate");
  res.report = rep;
  fs::create_directories(out_dir);
  const OutputKind report_kind = output_kinds::calib_report(), calib_kind = output_kinds::calibration();
  write_text_atomic(out_dir / "calib_report.json", rep.dump(2) + "\n", &report_kind);
  calib::write_calibration(out, c, kCalibrationMark, &calib_kind);
  return res;
}

}  // namespace sltwin::app
