// `sltwin study trajectory` (paper Fig. 8 and Sec. V.A): the camera approaches the brushed-
// aluminium cube from 1300 to 450 mm at 1-7 cm/s; each capture is rendered with the rig moving,
// reconstructed and localized by point-to-plane ICP; the camera's XYZ is compared with what the
// "robot" reports (the true trajectory, read with a timing offset and timestamp jitter), the
// timing offset is estimated by aligning the two trajectories, and the pose precision is
// measured at rest.
#include <algorithm>
#include <cmath>

#include "localize.h"
#include "study_core.h"
#include "sltwin/core/error.h"
#include "sltwin/core/rng.h"
#include "sltwin/pose/model.h"
#include "sltwin/sim/render.h"

namespace sltwin::app {

namespace {
using nlohmann::json;

// The approach: the cube's position in the device frame goes from `start` to `end` along a
// straight line, the path split into equal-length segments, each travelled at its own speed.
struct Approach {
  Eigen::Vector3d start, end;
  std::vector<double> speeds;  // m/s, one per segment
  double length() const { return (end - start).norm(); }
  Eigen::Vector3d dir() const { return (end - start) / length(); }
  double segment() const { return length() / double(speeds.size()); }
  // Time to travel s metres, and back.
  double time_at(double s) const {
    double t = 0;
    for (std::size_t i = 0; i < speeds.size(); ++i) {
      const double a = i * segment(), part = std::clamp(s - a, 0.0, segment());
      t += part / speeds[i];
    }
    return t;
  }
  double travel_at(double t) const {
    double s = 0;
    for (double v : speeds) {
      const double dt = segment() / v;
      if (t <= dt) return s + std::max(t, 0.0) * v;
      s += segment();
      t -= dt;
    }
    return length();
  }
  double speed_at(double t) const {
    const double s = travel_at(t);
    const int i = std::min(int(s / segment()), int(speeds.size()) - 1);
    return t >= time_at(length()) ? 0.0 : speeds[std::size_t(i)];
  }
  double duration() const { return time_at(length()); }
  // The device's position (world = device frame at the start, cube fixed at `start`).
  Eigen::Vector3d device_at(double t) const { return -travel_at(t) * dir(); }
};

class TrajectoryStudy final : public Study {
 public:
  std::string name() const override { return "trajectory"; }
  std::string title() const override { return "6DOF tracking along an approach, trueness and precision at rest (paper Fig. 8, Sec. V.A)"; }
  std::string default_scene() const override { return "trajectory_cube.yaml"; }

  void quick_sizes() override {
    spacing_mm_ = 400;
    rest_distances_ = {0.5};
    rest_captures_ = 2;
  }
  void full_sizes() override { every_capture_ = true; }
  std::unique_ptr<Study> clone() const override { return std::make_unique<TrajectoryStudy>(*this); }

  void read(const YamlReader& cfg) override {
    if (cfg.has("speeds_cm_s")) {
      speeds_.clear();
      for (double x : cfg.get<std::vector<double>>("speeds_cm_s")) {
        if (!(x > 0 && x <= 50)) cfg.fail("speeds_cm_s", "speeds must lie in (0, 50] cm/s");
        speeds_.push_back(x / 100);
      }
    }
    auto vec3 = [&](const char* key, Eigen::Vector3d& v) {
      if (!cfg.has(key)) return;
      const auto x = cfg.get<std::vector<double>>(key);
      if (x.size() != 3) cfg.fail(key, "needs 3 numbers [x, y, z] (m, device frame)");
      for (double c : x)
        if (!std::isfinite(c)) cfg.fail(key, "must be finite");
      v = Eigen::Vector3d(x[0], x[1], x[2]);
    };
    vec3("start_position_m", start_);
    vec3("end_position_m", end_);
    cfg.opt("capture_spacing_mm", spacing_mm_);
    cfg.opt("every_capture", every_capture_);
    cfg.opt("capture_interval_s", interval_);
    if (cfg.has("rest_distances_m")) rest_distances_ = cfg.get<std::vector<double>>("rest_distances_m");
    cfg.opt("rest_captures", rest_captures_);
    cfg.opt("time_offset_ms", offset_ms_);
    cfg.opt("timestamp_jitter_ms", jitter_ms_);
    cfg.opt("init_offset_mm", init_mm_);
    cfg.opt("init_offset_deg", init_deg_);
  }

  void validate(const YamlReader& cfg) override {
    if (speeds_.empty()) cfg.fail("speeds_cm_s", "needs at least one speed");
    for (const auto* v : {&start_, &end_})
      if (!(v->z() >= 0.3 && v->z() <= 3)) cfg.fail(v == &start_ ? "start_position_m" : "end_position_m", "z must be in [0.3, 3] m");
    if (!((start_ - end_).norm() > 0.01)) cfg.fail("end_position_m", "must be at least 10 mm from start_position_m");
    if (!(spacing_mm_ >= 1 && spacing_mm_ <= 2000)) cfg.fail("capture_spacing_mm", "must be in [1, 2000] mm");
    if (!(interval_ >= 0.05 && interval_ <= 10)) cfg.fail("capture_interval_s", "must be in [0.05, 10] s");
    if (rest_distances_.size() > 10) cfg.fail("rest_distances_m", "at most 10 distances");
    for (double d : rest_distances_)
      if (!(d >= 0.3 && d <= 3)) cfg.fail("rest_distances_m", "distances must lie in [0.3, 3] m");
    if (rest_captures_ < 0 || rest_captures_ > 50 || (rest_captures_ == 1))
      cfg.fail("rest_captures", "must be 0 or in [2, 50] (a standard deviation needs two)");
    if (!(std::abs(offset_ms_) <= 1000)) cfg.fail("time_offset_ms", "must be in [-1000, 1000] ms");
    if (!(jitter_ms_ >= 0 && jitter_ms_ <= 1000)) cfg.fail("timestamp_jitter_ms", "must be in [0, 1000] ms");
    if (!(init_mm_ >= 0 && init_mm_ <= 20)) cfg.fail("init_offset_mm", "must be in [0, 20] mm");
    if (!(init_deg_ >= 0 && init_deg_ <= 10)) cfg.fail("init_offset_deg", "must be in [0, 10] deg");
    if (captures().size() < 3) cfg.fail("capture_spacing_mm", "the approach needs at least 3 captures to align the trajectories");
    if (captures().size() > 2000) cfg.fail("capture_spacing_mm", "more than 2000 captures along the approach");
  }

  json resolved() const override {
    std::vector<double> cm;
    for (double v : speeds_) cm.push_back(v * 100);
    return {{"speeds_cm_s", cm},
            {"start_position_m", {start_.x(), start_.y(), start_.z()}},
            {"end_position_m", {end_.x(), end_.y(), end_.z()}},
            {"capture_spacing_mm", spacing_mm_},
            {"every_capture", every_capture_},
            {"capture_interval_s", interval_},
            {"rest_distances_m", rest_distances_},
            {"rest_captures", rest_captures_},
            {"time_offset_ms", offset_ms_},
            {"timestamp_jitter_ms", jitter_ms_},
            {"init_offset_mm", init_mm_},
            {"init_offset_deg", init_deg_}};
  }

  std::vector<StudyPoint> plan(const BaseScene& base, std::uint64_t seed) const override {
    std::vector<StudyPoint> pts;
    const Approach a = approach();
    const std::vector<double> ts = captures();
    for (std::size_t k = 0; k < ts.size(); ++k) {
      // The rig's path over this capture, as waypoints on the capture's clock (t = 0 at its
      // first exposure): exact for the piecewise-constant speed, segment ends included.
      const double t0 = ts[k];
      std::vector<double> knots{0.0};
      for (std::size_t i = 1; i < speeds_.size(); ++i) {
        const double tb = a.time_at(i * a.segment()) - t0;
        if (tb > 1e-6 && tb < kWindow) knots.push_back(tb);
      }
      knots.push_back(kWindow);
      YAML::Node wps(YAML::NodeType::Sequence);
      for (double u : knots) {
        YAML::Node w(YAML::NodeType::Map);
        const Eigen::Vector3d d = a.device_at(t0 + u);
        w["t_s"] = yaml_value(u);
        w["position"] = yaml_vec({d.x(), d.y(), d.z()});
        w["rotation_deg"] = yaml_vec({0, 0, 0});
        wps.push_back(w);
      }
      YAML::Node motion(YAML::NodeType::Map);
      motion["waypoints"] = wps;
      std::vector<std::pair<std::string, YAML::Node>> sets = {
          {"seed", YAML::Node(seed + std::uint64_t(k))},
          {"objects.0.pose.position", yaml_vec({start_.x(), start_.y(), start_.z()})},
          {"rig.motion", motion}};
      char id[48];
      std::snprintf(id, sizeof id, "approach_%04zu", k);
      pts.push_back({id, {{"kind", "approach"}, {"capture", int(k)}, {"capture_start_s", t0}}, base.text_with(sets)});
    }
    for (double d : rest_distances_)
      for (int k = 0; k < rest_captures_; ++k) {
        // At rest on the approach line where the cube is at depth d (device frame): the rig
        // travelled s along it.
        const double s = (start_.z() - d) / (start_.z() - end_.z()) * a.length();
        const Eigen::Vector3d dev = -s * a.dir();
        std::vector<std::pair<std::string, YAML::Node>> sets = {
            {"seed", YAML::Node(seed + 1000 + std::uint64_t(k))},
            {"objects.0.pose.position", yaml_vec({start_.x(), start_.y(), start_.z()})},
            {"rig.pose.position", yaml_vec({dev.x(), dev.y(), dev.z()})}};
        pts.push_back({point_id("rest_d", d) + "_capture" + std::to_string(k),
                       {{"kind", "rest"}, {"capture", k}, {"rest_distance_m", d}}, base.text_with(sets)});
      }
    return pts;
  }

  json compute(const StudyPoint& p, const BaseScene& base, int threads) const override {
    const scenes::Scene scene = base.load(p.scene_text, p.id);
    if (scene.objects.empty()) throw InputError(base.path(), "objects", "the trajectory study needs the tracked object first");
    const auto& obj = scene.objects[0];
    sim::RenderResult r = render_point(scene, threads);
    // The camera's timestamp of the 3D image: mid-exposure of its middle frame, from the
    // stack's own metadata (as hardware would give it).
    // The capture's waypoints cover kWindow seconds; a longer capture would see the rig stop.
    const double duration = r.meta.frames.back().timestamp_s + r.meta.exposure_s;
    if (duration > kWindow)
      throw InputError(base.path(), "sensor.max_exposure_s",
                       "a capture lasts " + format_number(duration) + " s, longer than the study's " + format_number(kWindow) +
                           " s path window per capture");
    const int mid = int(r.meta.frames.size()) / 2;
    const double t_img = r.meta.frames[std::size_t(mid)].timestamp_s + 0.5 * r.meta.exposure_s;
    const Pose world_from_left = scene.device_motion.at(t_img) * scene.rig.device_from_left;
    const Pose truth = world_from_left.inverse() * obj.world_from_object;
    // The fit starts from the truth moved by init_offset in seeded directions (the tracker's
    // prediction error; the tracker itself runs over a sequence in `sltwin track`).
    Rng rng(hash_coords({scene.seed, 0x545241ull}));  // "TRA"
    auto unit = [&] { return rng.normal3().normalized(); };
    Pose d = Pose::Identity();
    d.linear() = Eigen::AngleAxisd(init_deg_ * M_PI / 180, unit()).toRotationMatrix();
    d.translation() = init_mm_ * 1e-3 * unit();
    const LocalizeArgs la;  // the `sltwin localize` defaults
    const pose::PointModel model = pose::sample_mesh(obj.mesh, la.spacing_mm * 1e-3, 1);
    const recon::ReconResult rec = recon::reconstruct(sim::take_stack(r), r.calib, recon_options(scene, threads));
    const ObjectFit of = fit_object(cloud_of(rec), model, truth * d, la);
    const Pose est = of.fit.scene_from_model;
    const Pose err = truth.inverse() * est;
    const bool moving = p.params["kind"] == "approach";
    const double T = moving ? p.params["capture_start_s"].get<double>() + t_img : 0.0;
    // What the robot reports at the camera's timestamp T: the true pose at T - offset, plus a
    // timestamp jitter drawn per capture. Its relative velocity (left-camera frame) serves the
    // alignment: the report moves by v tau when the robot's clock moves by tau.
    const Approach a = approach();
    Rng jr(hash_coords({scene.seed, 0x4a4954ull}));  // "JIT"
    const double t_robot = T - offset_ms_ * 1e-3 + jitter_ms_ * 1e-3 * jr.normal();
    const Pose left_from_device = scene.rig.device_from_left.inverse();
    auto robot_at = [&](double t) {
      const Eigen::Vector3d dev = moving ? a.device_at(t) : Eigen::Vector3d(scene.world_from_device.translation());
      return Eigen::Vector3d(left_from_device * (obj.world_from_object.translation() - dev));
    };
    const Eigen::Vector3d rob = robot_at(t_robot);
    // d/dt of left_from_device (cube - device(t)), the device moving at -speed dir.
    const Eigen::Vector3d vel = moving ? Eigen::Vector3d(left_from_device.linear() * (a.speed_at(t_robot) * a.dir()))
                                         : Eigen::Vector3d::Zero();
    const Eigen::Vector3d tt = truth.translation(), et = est.translation();
    const Eigen::Vector3d rv = Eigen::AngleAxisd(est.linear()).angle() * Eigen::AngleAxisd(est.linear()).axis();
    return json::array({{{"kind", p.params["kind"]},
                         {"capture", p.params["capture"]},
                         {"rest_distance_m", moving ? std::nan("") : p.params["rest_distance_m"].get<double>()},
                         {"time_s", T},
                         {"speed_cm_s", moving ? 100 * a.speed_at(T) : 0.0},
                         {"exposure_ms", r.meta.exposure_s * 1e3},
                         {"true_x_m", tt.x()}, {"true_y_m", tt.y()}, {"true_z_m", tt.z()},
                         {"cam_x_m", et.x()}, {"cam_y_m", et.y()}, {"cam_z_m", et.z()},
                         {"cam_rx_rad", rv.x()}, {"cam_ry_rad", rv.y()}, {"cam_rz_rad", rv.z()},
                         {"robot_x_m", rob.x()}, {"robot_y_m", rob.y()}, {"robot_z_m", rob.z()},
                         {"rel_vx_m_s", vel.x()}, {"rel_vy_m_s", vel.y()}, {"rel_vz_m_s", vel.z()},
                         {"error_vs_truth_um", err.translation().norm() * 1e6},
                         {"error_vs_truth_mrad", Eigen::AngleAxisd(err.linear()).angle() * 1e3},
                         {"converged", of.fit.converged ? 1 : 0},
                         {"scene_points", double(of.scene_points)},
                         {"inliers", double(of.fit.inliers)},
                         {"rmse_um", of.fit.rmse_m * 1e6}}});
  }

  StudySummary summarize(const std::vector<json>& rows) const override;

 private:
  // How long each capture's waypoints run: longer than any 15-frame capture (15 x 52 ms).
  static constexpr double kWindow = 1.0;
  Approach approach() const { return {start_, end_, speeds_}; }
  // Start times of the approach's captures: one per capture_spacing_mm of travel, or with
  // every_capture one per capture_interval_s (back to back at the camera's 3D rate).
  std::vector<double> captures() const {
    const Approach a = approach();
    std::vector<double> ts;
    if (every_capture_) {
      for (double t = 0; t <= a.duration() - 0.5 * kWindow; t += interval_) ts.push_back(t);
    } else {
      const double step = spacing_mm_ * 1e-3;
      // The last capture must end on the path: stop a capture's travel before the end.
      for (double s = 0; s <= a.length() + 1e-9; s += step) {
        const double t = a.time_at(s);
        if (t + 0.5 * kWindow > a.duration() + 1e-9 && s > 0) break;
        ts.push_back(t);
      }
    }
    return ts;
  }

  std::vector<double> speeds_{0.01, 0.03, 0.05, 0.07};
  Eigen::Vector3d start_{0.03, -0.02, 1.3}, end_{-0.01, 0.01, 0.45};
  double spacing_mm_ = 20;
  bool every_capture_ = false;
  double interval_ = 0.5;
  std::vector<double> rest_distances_{0.5, 1.3};
  int rest_captures_ = 5;
  double offset_ms_ = 50, jitter_ms_ = 10;
  double init_mm_ = 3, init_deg_ = 2;
};

double num(const json& r, const char* k) { return r[k].is_number() ? r[k].get<double>() : std::nan(""); }

StudySummary TrajectoryStudy::summarize(const std::vector<json>& rows) const {
  StudySummary out;
  std::vector<const json*> ap;
  for (const json& r : rows)
    if (r["kind"] == "approach") ap.push_back(&r);
  std::sort(ap.begin(), ap.end(), [](const json* a, const json* b) { return num(*a, "time_s") < num(*b, "time_s"); });
  auto vec = [](const json& r, const char* p) {
    const std::string s(p);
    return Eigen::Vector3d(num(r, (s + "x_m").c_str()), num(r, (s + "y_m").c_str()), num(r, (s + "z_m").c_str()));
  };
  auto rel_v = [](const json& r) { return Eigen::Vector3d(num(r, "rel_vx_m_s"), num(r, "rel_vy_m_s"), num(r, "rel_vz_m_s")); };
  // The timing offset that best aligns the camera's trajectory with the robot's: the robot's
  // report moves by v tau when its clock is shifted by tau, so least squares gives
  // tau = sum v.(cam - robot) / sum |v|^2 over the captures that converged.
  double num_t = 0, den_t = 0;
  for (const json* r : ap)
    if (num(*r, "converged") > 0) {
      const Eigen::Vector3d v = rel_v(*r);
      num_t += v.dot(vec(*r, "cam_") - vec(*r, "robot_"));
      den_t += v.squaredNorm();
    }
  const double tau = den_t > 0 ? num_t / den_t : std::nan("");
  // The same alignment against the truth at the camera's timestamp: the camera's own time bias
  // (the instant its 3D image effectively shows, relative to mid-exposure of the middle frame).
  double num_b = 0;
  for (const json* r : ap)
    if (num(*r, "converged") > 0) num_b += rel_v(*r).dot(vec(*r, "cam_") - vec(*r, "true_"));
  const double beta = den_t > 0 ? num_b / den_t : std::nan("");
  std::vector<double> dist, tr_robot, tr_corr, tr_truth, t, speed;
  std::vector<double> xs[3][3];  // [cam, robot, truth][axis]
  double tr_max = 0, trc_max = 0, trt_max = 0;
  int failed = 0;
  for (const json* r : ap) {
    const Eigen::Vector3d c = vec(*r, "cam_"), b = vec(*r, "robot_"), g = vec(*r, "true_");
    const double z = g.norm();
    const bool ok = num(*r, "converged") > 0;
    if (!ok) ++failed;
    const double e1 = ok ? 100 * (c - b).norm() / z : std::nan("");
    const double e2 = ok ? 100 * (c - b - tau * rel_v(*r)).norm() / z : std::nan("");
    const double e3 = ok ? 100 * (c - g).norm() / z : std::nan("");
    if (ok) tr_max = std::max(tr_max, e1), trc_max = std::max(trc_max, e2), trt_max = std::max(trt_max, e3);
    dist.push_back(g.z());
    tr_robot.push_back(e1);
    tr_corr.push_back(e2);
    tr_truth.push_back(e3);
    t.push_back(num(*r, "time_s"));
    speed.push_back(num(*r, "speed_cm_s"));
    for (int a = 0; a < 3; ++a) {
      xs[0][a].push_back(ok ? 1e3 * c[a] : std::nan(""));
      xs[1][a].push_back(1e3 * b[a]);
      xs[2][a].push_back(1e3 * g[a]);
    }
  }
  // Precision at rest: per distance, the largest per-axis standard deviation of the estimated
  // translation and rotation (rotation vectors about their mean, small angles) over the captures.
  std::vector<double> rd, pu, pm;
  for (double d : rest_distances_) {
    std::vector<Eigen::Vector3d> tv, rv;
    for (const json& r : rows)
      if (r["kind"] == "rest" && std::abs(num(r, "rest_distance_m") - d) < 1e-9 && num(r, "converged") > 0) {
        tv.push_back(vec(r, "cam_"));
        rv.push_back(Eigen::Vector3d(num(r, "cam_rx_rad"), num(r, "cam_ry_rad"), num(r, "cam_rz_rad")));
      }
    auto max_sd = [](const std::vector<Eigen::Vector3d>& v) {
      if (v.size() < 2) return std::nan("");
      Eigen::Vector3d m = Eigen::Vector3d::Zero(), s = Eigen::Vector3d::Zero();
      for (const auto& x : v) m += x;
      m /= double(v.size());
      for (const auto& x : v) s += (x - m).cwiseAbs2();
      return std::sqrt(s.maxCoeff() / double(v.size() - 1));
    };
    rd.push_back(d);
    pu.push_back(1e6 * max_sd(tv));
    pm.push_back(1e3 * max_sd(rv));
  }
  auto nearest = [&](const std::vector<double>& v, double at) {
    std::size_t best = 0;
    for (std::size_t i = 1; i < rd.size(); ++i)
      if (std::abs(rd[i] - at) < std::abs(rd[best] - at)) best = i;
    return rd.empty() ? std::nan("") : v[best];
  };
  auto max_finite = [](const std::vector<double>& v) {
    double m = std::nan("");
    for (double x : v)
      if (std::isfinite(x)) m = std::isfinite(m) ? std::max(m, x) : x;
    return m;
  };
  const bool any = ap.size() > std::size_t(failed);
  out.values["trueness_pct_max"] = any ? tr_max : std::nan("");
  out.values["trueness_pct_max_offset_corrected"] = any ? trc_max : std::nan("");
  out.values["trueness_pct_max_vs_truth"] = any ? trt_max : std::nan("");
  out.values["time_offset_ms_estimated"] = 1e3 * tau;
  out.values["time_offset_ms_configured"] = offset_ms_;
  out.values["camera_time_bias_ms"] = 1e3 * beta;
  out.values["captures"] = double(ap.size());
  out.values["captures_failed"] = double(failed);
  out.values["precision_um_static"] = nearest(pu, 0.5);
  out.values["precision_mrad_static"] = nearest(pm, 0.5);
  out.values["precision_um_static_max"] = max_finite(pu);
  out.values["precision_mrad_static_max"] = max_finite(pm);
  out.doc = {
      {"trueness_pct_max", "largest |camera XYZ - robot XYZ| over the approach, % of distance (robot = truth read with the configured time offset and jitter)"},
      {"trueness_pct_max_offset_corrected", "the same after shifting the robot's clock by the estimated offset (%)"},
      {"trueness_pct_max_vs_truth", "largest |camera XYZ - true XYZ| at the camera's timestamp, % of distance"},
      {"time_offset_ms_estimated", "camera-robot offset that best aligns the two trajectories (least squares, ms)"},
      {"time_offset_ms_configured", "the offset the robot's timestamps were given (ms)"},
      {"camera_time_bias_ms", "when the 3D image effectively shows the scene, relative to its timestamp (least squares against the truth, ms; negative: earlier). The estimated offset is about the configured one plus this"},
      {"captures", "captures along the approach"},
      {"captures_failed", "approach captures whose ICP did not converge (left out of the figures)"},
      {"precision_um_static", "at rest, nearest 0.5 m: largest per-axis standard deviation of the estimated translation (um)"},
      {"precision_mrad_static", "the same for the rotation (mrad)"},
      {"precision_um_static_max", "largest per-axis translation standard deviation over the rest distances (um)"},
      {"precision_mrad_static_max", "the same for the rotation (mrad)"}};
  const char* axis[3] = {"X", "Y", "Z"};
  Plot p1{"xyz.png", "Object position from the camera and from the robot (paper Fig. 8)", "time (s)", "position in the left-camera frame (mm)",
          false, false, {}, {}, {}};
  for (int a = 0; a < 3; ++a) {
    p1.series.push_back({std::string(axis[a]) + " robot", t, xs[1][a], {}, "-"});
    p1.series.push_back({std::string(axis[a]) + " camera", t, xs[0][a], {}, "o"});
  }
  Plot p2{"trueness.png", "Trueness along the approach", "distance (m)", "|camera - reference| (% of distance)", false, false, {}, {}, {}};
  p2.series.push_back({"against the robot", dist, tr_robot, {}, "o-"});
  p2.series.push_back({"robot clock corrected by the estimated offset", dist, tr_corr, {}, "s-"});
  p2.series.push_back({"against the truth", dist, tr_truth, {}, "x--"});
  p2.hlines.push_back({1.0, "paper: within 1 %"});
  Plot p3{"speed.png", "Approach speed profile", "time (s)", "speed (cm/s)", false, false, {}, {}, {}};
  p3.series.push_back({"speed at each capture", t, speed, {}, "o-"});
  out.plots = {p1, p2, p3};
  char b[96];
  auto fmt = [&](const char* f, double v) {
    std::snprintf(b, sizeof b, f, v);
    return std::string(std::isfinite(v) ? b : "n/a");
  };
  out.paper.push_back({"XYZ trueness, 450-1300 mm, up to 7 cm/s (Sec. V.A)", "within 1 % of distance", fmt("%.3f %% (max)", tr_max), tr_max / 1.0});
  out.paper.push_back({"camera-robot timing offset (Sec. V.A)", "< 100 ms", fmt("%.0f ms estimated", 1e3 * tau), 1e3 * tau / 100});
  out.paper.push_back({"6DOF precision at rest, up to 1.3 m (Sec. V.A)", "< 50 um and < 1 mrad",
                       fmt("%.1f um", max_finite(pu)) + fmt(", %.3f mrad", max_finite(pm)), max_finite(pu) / 50});
  out.paper.push_back({"localization precision at 500 mm (abstract)", "20 um and 0.3 mrad",
                       fmt("%.1f um", nearest(pu, 0.5)) + fmt(", %.3f mrad", nearest(pm, 0.5)), nearest(pu, 0.5) / 20});
  out.notes_md =
      "- The rig moves toward the cube (the base scene's first object) along a straight line from start_position_m to "
      "end_position_m (the cube's position in the device frame); the path is split into equal-length segments travelled at "
      "speeds_cm_s. Each capture is rendered with the rig on that path (waypoints, exact across segment ends), "
      "reconstructed with the true calibration and localized by point-to-plane ICP with the `sltwin localize` defaults.\n"
      "- Each fit starts from the true pose moved by init_offset_mm and init_offset_deg in seeded directions, which stands "
      "for the tracker's prediction error; the captures are independent points (resumable, parallel). `sltwin track` runs "
      "the sequential tracker over stacks.\n"
      "- The camera's timestamp is mid-exposure of the middle frame (from the stack's metadata). The robot reports the "
      "true trajectory at that time minus time_offset_ms, plus a timestamp error of timestamp_jitter_ms (standard "
      "deviation). The offset estimate is the least-squares shift of the robot's clock, using the relative velocity.\n"
      "- A moving capture's 3D image does not show the scene at its timestamp exactly: the code is a blend of 15 frames "
      "over the capture, and the fitted instant (camera_time_bias_ms, the same alignment against the truth) is part of "
      "what a camera-robot offset estimate absorbs.\n"
      "- At rest: rest_captures captures at each of rest_distances_m (same scene, fresh sensor noise; the speckle is off "
      "in the default scene, as in the motion study). Precision is the largest per-axis standard deviation.\n"
      "- The default scene holds the cube alone, a convex object, so interreflection adds nothing and is off.";
  return out;
}
}  // namespace

std::unique_ptr<Study> make_trajectory_study() { return std::make_unique<TrajectoryStudy>(); }

}  // namespace sltwin::app
