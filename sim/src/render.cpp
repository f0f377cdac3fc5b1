#include "sltwin/sim/render.h"

#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <complex>
#include <map>

#include "sltwin/calib/projector.h"
#include "sltwin/core/io.h"
#include "sltwin/core/progress.h"
#include "sltwin/core/rng.h"
#include "sltwin/materials/brdf.h"
#include "sltwin/sim/ray_scene.h"
#include "sltwin/sim/sensor.h"
#include "sltwin/sim/speckle.h"
#include "sltwin/sim/spectral.h"

namespace sltwin::sim {

namespace {

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// One supersample of one pixel: the hit point in the projector frame and its signal rate
// (e-/s) for a fringe factor of 1. rate == 0 means no light from the projector.
struct Sample {
  Eigen::Vector3f xp;
  float rate;
  // Speckle on: the coherent surface field sqrt(rate) exp(i phase) for the projector centre
  // as the source (sim/speckle.h); the per-source path differences are applied per frequency.
  std::complex<float> field;
};

struct CameraSetup {
  calib::CameraIntrinsics K;
  Pose world_from_cam;
};

struct Shading {
  const RayScene& rays;
  const scenes::Scene& scene;
  Pose projector_from_world;
  Eigen::Vector3d projector_center_world;
  double e_per_radiance;
};

// Is the world point x (with unit normal n facing the viewer) lit by the projector?
// Returns the mean irradiance (W/m^2, fringe factor 1), 0 when facing away or shadowed.
double projector_irradiance(const Shading& sh, const Eigen::Vector3d& x, const Eigen::Vector3d& n, long& rays) {
  const Eigen::Vector3d xp = sh.projector_from_world * x;
  const Eigen::Vector3d np = sh.projector_from_world.linear() * n;
  const double e = calib::mean_irradiance(sh.scene.rig.projector, xp, np);
  if (e <= 0) return 0;
  const Eigen::Vector3d to = sh.projector_center_world - x;
  const double dist = to.norm();
  const float eps = 1e-5f * float(1.0 + x.norm());
  ++rays;
  if (sh.rays.occluded(x.cast<float>(), (to / dist).cast<float>(), eps, float(dist) - eps)) return 0;
  return e;
}

}  // namespace

RenderResult render(const scenes::Scene& scene, const RenderOptions& opt) {
  const auto t_start = Clock::now();
  RenderResult res;
  const auto& rig = scene.rig;
  const auto& proj = rig.projector;
  const int W = rig.left.width, H = rig.left.height;
  const int n = scene.render.supersampling;
  const int nss = n * n;
  const int F = int(proj.patterns.size());

  std::vector<mesh::TriangleMesh> world;
  for (const auto& o : scene.objects) {
    mesh::TriangleMesh m = o.mesh;
    m.transform(o.world_from_object);
    world.push_back(std::move(m));
  }
  const RayScene rays(std::move(world));
  res.timings_ms["build_bvh"] = ms_since(t_start);

  const CameraSetup cams[2] = {{rig.left, scene.world_from_left()}, {rig.right, scene.world_from_right()}};
  // The emitted line (projector wavelength plus drift) sets the fringe and speckle wavenumber,
  // the photon energy and where the line sits in each pixel's filter cone.
  const double lambda_laser = laser_wavelength_nm(rig) * 1e-9;
  const Shading sh{rays, scene, scene.world_from_projector().inverse(),
                   scene.world_from_projector().translation(),
                   electrons_per_radiance(rig.sensor, rig.f_number, rig.transmission, lambda_laser)};
  // Per pixel: the laser's filter factor (chief ray angle +- the f/F# cone; 1 on axis for a
  // telecentric lens) and, with the sun on, its in-band irradiance through the same cone.
  const ImageF laser_filter[2] = {laser_filter_factor_map(rig, rig.left), laser_filter_factor_map(rig, rig.right)};
  const double cone = marginal_half_angle(rig.f_number);
  std::vector<double> sun_table;  // in-band W/m^2 (lens included) against chief angle, 0..max
  double sun_table_step = 0;
  if (scene.sun.enabled) {
    const SolarSpectrum spectrum = load_solar_spectrum(*solar_spectrum_from_name(scene.sun.spectrum));
    double max_chief = 0;
    for (const auto* K : {&rig.left, &rig.right})
      for (const Eigen::Vector2d& c : {Eigen::Vector2d(0, 0), Eigen::Vector2d(K->width - 1, 0),
                                      Eigen::Vector2d(0, K->height - 1), Eigen::Vector2d(K->width - 1, K->height - 1)})
        max_chief = std::max(max_chief, chief_ray_angle(*K, rig.telecentric, c));
    const int nodes = rig.telecentric ? 1 : 65;
    sun_table_step = nodes > 1 ? 1.001 * max_chief / (nodes - 1) : 0;
    for (int i = 0; i < nodes; ++i)
      sun_table.push_back(scene.sun.scale * lens_transmission(rig) *
                          cone_averaged_in_band_irradiance(spectrum, rig.filter, i * sun_table_step, cone));
  }
  auto sun_in_band = [&](double chief) {
    if (sun_table.size() == 1) return sun_table[0];
    const double u = chief / sun_table_step;
    const int i = std::min(int(u), int(sun_table.size()) - 2);
    return sun_table[i] + (u - i) * (sun_table[i + 1] - sun_table[i]);
  };
  // Electrons per radiance for the sun's in-band light (the filter and lens are in sun_table).
  const double sun_e_per_radiance = electrons_per_radiance(rig.sensor, rig.f_number, 1.0, rig.filter.centre_nm * 1e-9);
  const Eigen::Vector3d to_sun = scene.sun.direction_to_sun;
  ImageF sun_rate[2] = {ImageF(W, H, 0.f), ImageF(W, H, 0.f)};
  ImageF chief[2] = {ImageF(W, H, 0.f), ImageF(W, H, 0.f)};
  if (scene.sun.enabled && !rig.telecentric)
    for (int c = 0; c < 2; ++c)
      for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) chief[c](x, y) = float(chief_ray_angle(c ? rig.right : rig.left, false, Eigen::Vector2d(x, y)));

  SpeckleParams speckle;
  speckle.enabled = scene.render.speckle;
  speckle.cell_m = scene.render.speckle_cell_um * 1e-6;
  speckle.height_range_m = scene.render.speckle_height_range_um * 1e-6;
  const double k_laser = 2.0 * M_PI / lambda_laser;
  std::vector<Pose> object_from_world;
  for (const auto& o : scene.objects) object_from_world.push_back(o.world_from_object.inverse());
  // Shading frame at a hit: the normal, and the object's local x axis (else y) projected into
  // the tangent plane as the anisotropy direction (brushing); surface coordinates in metres
  // along those axes in the object frame; the spatially varying material resolved there.
  auto surface_point = [&](const scenes::SceneObject& obj, const materials::Material& mat, int mesh,
                           const Eigen::Vector3d& X, const Eigen::Vector3d& nrm, double footprint_m) {
    const Eigen::Matrix3d Rw = obj.world_from_object.linear();
    Eigen::Vector3d t = Rw.col(0) - nrm * nrm.dot(Rw.col(0));
    if (t.norm() < 1e-3) t = Rw.col(1) - nrm * nrm.dot(Rw.col(1));
    const materials::Frame frame = materials::make_frame(nrm, t.normalized());
    const Eigen::Vector3d local = object_from_world[mesh] * X;
    const Eigen::Vector2d uv(local.dot(Rw.transpose() * frame.t), local.dot(Rw.transpose() * frame.b));
    return materials::at_surface_point(mat.bsdf, frame, uv, hash_coords({0x5a7fu, std::uint64_t(obj.id)}), footprint_m);
  };
  // The mirror's true state per frame: commanded + drift over the nominal 10 ms frame clock +
  // jitter (a temporal process, so drawn from the capture seed). Zero jitter and drift give
  // exactly the commanded state.
  res.mirror.resize(F);
  for (int f = 0; f < F; ++f) {
    MirrorFrame& m = res.mirror[f];
    m.commanded_tilt_rad = proj.patterns[f].tilt_rad;
    m.commanded_piston_m = proj.piston_for_phase(proj.patterns[f].phase_rad);
    Rng rng(hash_coords({scene.seed, 0x4d454d53ull, std::uint64_t(f)}));  // "MEMS"
    const double t = f * 10e-3;
    m.tilt_rad = m.commanded_tilt_rad + 1e-6 * (proj.tilt_drift_urad_per_s * t + proj.tilt_jitter_urad * rng.normal());
    m.piston_m = m.commanded_piston_m + 1e-9 * (proj.piston_drift_nm_per_s * t + proj.piston_jitter_nm * rng.normal());
  }
  tbb::task_arena arena(opt.threads > 0 ? opt.threads : tbb::task_arena::automatic);
  Progress progress("render", 2L * H + 2L * F, opt.progress);

  // 1. Geometry pass: trace every supersample once; keep what the frames need.
  const auto t_trace = Clock::now();
  std::vector<Sample> samples[2];
  std::vector<long> ray_rows[2] = {std::vector<long>(H, 0), std::vector<long>(H, 0)};
  for (int c = 0; c < 2; ++c) {
    samples[c].assign(std::size_t(W) * H * nss, Sample{Eigen::Vector3f::Zero(), 0.f, {0.f, 0.f}});
    CameraTruth& tr = res.truth[c];
    tr.depth = ImageF(W, H);
    tr.nx = ImageF(W, H);
    tr.ny = ImageF(W, H);
    tr.nz = ImageF(W, H);
    tr.object_id = ImageU16(W, H);
    tr.material_id = ImageU16(W, H);
    tr.valid = ImageU8(W, H);
    const CameraSetup& cam = cams[c];
    const CameraSetup& other = cams[1 - c];
    const Pose other_from_world = other.world_from_cam.inverse();
    const Pose cam_from_world = cam.world_from_cam.inverse();
    const Eigen::Vector3d origin = cam.world_from_cam.translation();
    const Eigen::Matrix3d R = cam.world_from_cam.linear();
    // Sunlight per supersample, blurred by the incoherent (Airy) PSF before pixel integration.
    std::vector<float> sun_grid(scene.sun.enabled ? std::size_t(W) * n * H * n : 0, 0.f);
    ImageU8 pure_px(W, H, 0);
    Image<int> mesh_px(W, H, -1);
    arena.execute([&] {
      tbb::parallel_for(0, H, [&](int y) {
        long row_rays = 0;
        for (int x = 0; x < W; ++x) {
          // Supersamples on a stratified n x n grid over the pixel [x-0.5, x+0.5]^2.
          // A pixel is "pure" when every supersample sees the same lit object: only then does
          // it have one true depth (mixed pixels at occlusion edges do not).
          int first_mesh = -2;
          bool pure = true;
          int sp_mesh = -1;
          Eigen::Vector3d sp_normal = Eigen::Vector3d::Zero();
          materials::SurfacePoint sp_cache;
          for (int sy = 0; sy < n; ++sy)
            for (int sx = 0; sx < n; ++sx) {
              const Eigen::Vector2d px(x - 0.5 + (sx + 0.5) / n, y - 0.5 + (sy + 0.5) / n);
              const Eigen::Vector3d dc = calib::unproject(cam.K, px).normalized();
              const Eigen::Vector3d dw = R * dc;
              Sample& s = samples[c][(std::size_t(y) * W + x) * nss + sy * n + sx];
              const Hit h = rays.intersect(origin.cast<float>(), dw.cast<float>());
              ++row_rays;
              if (first_mesh == -2) first_mesh = h.valid ? h.mesh : -1;
              if (!h.valid || h.mesh != first_mesh) pure = false;
              if (!h.valid) continue;
              const Eigen::Vector3d X = origin + double(h.t) * dw;
              Eigen::Vector3d nrm = rays.shading_normal(h).cast<double>();
              if (nrm.dot(dw) > 0) nrm = -nrm;
              // The material at this point: spatially varying parts (MLI wrinkles, solar-cell
              // grid lines) resolved from the object-local surface coordinates and the object,
              // never from the capture seed. Lighting uses its (possibly wrinkled) normal.
              const auto& obj = scene.objects[h.mesh];
              // Resolved once per pixel and flat facet: the wrinkle field varies over millimetres,
              // a pixel covers at most 0.5 mm in the working range, and grid lines are box-filtered
              // over the pixel's footprint.
              if (h.mesh != sp_mesh || (nrm - sp_normal).squaredNorm() > 1e-12) {
                sp_cache = surface_point(obj, scene.materials[obj.material_id - 1], h.mesh, X, nrm, double(h.t) / cam.K.fx);
                sp_mesh = h.mesh;
                sp_normal = nrm;
              }
              const materials::SurfacePoint& sp = sp_cache;
              const Eigen::Vector3d& sn = sp.frame.n;
              if (scene.sun.enabled && sn.dot(to_sun) > 0 && nrm.dot(to_sun) > 0) {
                // Incoherent sunlight: shadowed, reflected through the BRDF, in-band through
                // this pixel's filter cone; no speckle.
                const float eps = 1e-5f * float(1.0 + X.norm());
                ++row_rays;
                if (!rays.occluded(X.cast<float>(), to_sun.cast<float>(), eps, 1e30f)) {
                  const double L = materials::eval(sp.bsdf, sp.frame, to_sun, -dw) * sn.dot(to_sun) *
                                   sun_in_band(chief[c](x, y));
                  sun_grid[std::size_t(y * n + sy) * (W * n) + (x * n + sx)] =
                      float(L * sun_e_per_radiance * std::pow(dc.z(), 4));
                }
              }
              const double e = sn.dot(sh.projector_center_world - X) > 0 ? projector_irradiance(sh, X, sn, row_rays) : 0.0;
              if (e <= 0) {
                pure = false;
                continue;
              }
              const Eigen::Vector3d wi = (sh.projector_center_world - X).normalized();
              const double radiance = materials::eval(sp.bsdf, sp.frame, wi, -dw) * e;
              const double cos4 = std::pow(dc.z(), 4);
              s.xp = (sh.projector_from_world * X).cast<float>();
              s.rate = float(radiance * sh.e_per_radiance * cos4 * laser_filter[c](x, y));
              if (speckle.enabled) {
                // Surface micro-height (object-local, hashed by the object), the path from the
                // projector centre and the path to this camera's centre (= t, unit ray).
                const double hgt = micro_height(speckle, std::uint64_t(obj.id), object_from_world[h.mesh] * X);
                const double path = hgt * (wi.dot(nrm) + (-dw).dot(nrm)) + (X - sh.projector_center_world).norm() +
                                    double(h.t);
                const double phase = std::fmod(k_laser * path, 2.0 * M_PI);
                s.field = std::polar(float(std::sqrt(double(s.rate))), float(phase));
              }
            }
          pure_px(x, y) = pure ? 1 : 0;
          mesh_px(x, y) = first_mesh;
          // Truth: the ray through the pixel centre.
          const Eigen::Vector3d dc = calib::unproject(cam.K, Eigen::Vector2d(x, y)).normalized();
          const Eigen::Vector3d dw = R * dc;
          const Hit h = rays.intersect(origin.cast<float>(), dw.cast<float>());
          ++row_rays;
          if (!h.valid) continue;
          const Eigen::Vector3d X = origin + double(h.t) * dw;
          Eigen::Vector3d nrm = rays.shading_normal(h).cast<double>();
          if (nrm.dot(dw) > 0) nrm = -nrm;
          const Eigen::Vector3d Xc = cam_from_world * X;
          const Eigen::Vector3d nc = cam_from_world.linear() * nrm;
          tr.depth(x, y) = float(Xc.z());
          tr.nx(x, y) = float(nc.x());
          tr.ny(x, y) = float(nc.y());
          tr.nz(x, y) = float(nc.z());
          tr.object_id(x, y) = static_cast<unsigned short>(scene.objects[h.mesh].id);
          tr.material_id(x, y) = static_cast<unsigned short>(scene.objects[h.mesh].material_id);
          bool ok = Xc.z() >= rig.z_min_m && Xc.z() <= rig.z_max_m && projector_irradiance(sh, X, nrm, row_rays) > 0;
          if (ok) {
            const Eigen::Vector3d Xo = other_from_world * X;
            ok = Xo.z() > 0;
            if (ok) {
              const Eigen::Vector2d po = calib::project<double>(other.K, Xo);
              ok = po.x() >= 0.5 && po.x() <= other.K.width - 1.5 && po.y() >= 0.5 &&
                   po.y() <= other.K.height - 1.5;
            }
            if (ok) {
              const Eigen::Vector3d oo = other.world_from_cam.translation();
              const Eigen::Vector3d to = X - oo;
              const double dist = to.norm();
              const float eps = 1e-5f * float(1.0 + dist);
              ok = !rays.occluded(oo.cast<float>(), (to / dist).cast<float>(), 0.f, float(dist) - eps);
              ++row_rays;
            }
          }
          tr.valid(x, y) = ok ? 255 : 0;
        }
        ray_rows[c][y] = row_rays;
        progress.add();
      });
    });
    if (scene.sun.enabled) {
      OtfFilter(W * n, H * n, rig.sensor.pitch_um * 1e-6 / n, rig.filter.centre_nm * 1e-9, rig.f_number).apply(sun_grid);
      for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
          double sum = 0;
          for (int k = 0; k < nss; ++k) sum += sun_grid[std::size_t(y * n + k / n) * (W * n) + (x * n + k % n)];
          sun_rate[c](x, y) = float(sum / nss);
        }
    }
    // Rectification interpolates over 2x2 raw pixels, so a pixel next to a mixed one has no
    // clean code either: the truth mask keeps pixels whose 3x3 neighbourhood is pure and on
    // one object.
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        if (!tr.valid(x, y)) continue;
        bool clean = true;
        for (int dy = -1; dy <= 1 && clean; ++dy)
          for (int dx = -1; dx <= 1 && clean; ++dx) {
            const int xx = std::clamp(x + dx, 0, W - 1), yy = std::clamp(y + dy, 0, H - 1);
            clean = pure_px(xx, yy) && mesh_px(xx, yy) == mesh_px(x, y);
          }
        if (!clean) tr.valid(x, y) = 0;
      }
  }
  res.timings_ms["trace"] = ms_since(t_trace);
  for (int c = 0; c < 2; ++c)
    for (long r : ray_rows[c]) res.rays += r;

  // Fringe visibility against the path difference of the two arms, |gamma| = exp(-|dL|/L_c);
  // below 1e-4 the first order is exact in float and spares the exponential.
  auto coherence = [&](double dpath) {
    const double x = std::abs(dpath) / rig.laser.coherence_length_m;
    return x < 1e-4 ? 1.0 - x : coherence_visibility(rig.laser, dpath);
  };

  // 2. Shading pass: the noise-free signal rate of every frame, from the exact two-source
  // path difference. |x-p1| - |x-p2| = 2 x.(p2-p1) / (|x-p1| + |x-p2|) for p1 = -p2, which
  // keeps full precision in single-precision hit points.
  const auto t_shade = Clock::now();
  std::vector<ImageF> rate[2];
  for (int c = 0; c < 2; ++c) rate[c].assign(F, ImageF(W, H));
  if (speckle.enabled) {
    // Coherent: per camera and per source separation (frequency), the field of each source
    // through the pupil; the phase steps of that frequency differ only by the piston phase
    // between the two sources, so they reuse both fields.
    std::map<double, std::vector<int>> by_tilt;
    for (int f = 0; f < F; ++f) by_tilt[res.mirror[f].tilt_rad].push_back(f);
    std::vector<std::pair<int, double>> jobs;
    for (int c = 0; c < 2; ++c)
      for (const auto& [tilt, frames] : by_tilt) jobs.push_back({c, tilt});
    const double pitch = rig.sensor.pitch_um * 1e-6 / n;
    const PupilFilter pupil(W * n, H * n, pitch, lambda_laser, rig.f_number);
    arena.execute([&] {
      tbb::parallel_for(0, int(jobs.size()), [&](int j) {
        const int c = jobs[j].first;
        const double tilt = jobs[j].second;
        calib::FringeSources src = calib::fringe_sources(proj, tilt, 0.0);
        src.k = k_laser;
        const int gw = W * n;
        Field f1(std::size_t(gw) * H * n), f2(f1.size());
        std::vector<float> vis(f1.size(), 0.f);  // visibility of the cross term per supersample
        for (int y = 0; y < H; ++y)
          for (int x = 0; x < W; ++x)
            for (int k = 0; k < nss; ++k) {
              const Sample& sm = samples[c][(std::size_t(y) * W + x) * nss + k];
              const std::size_t g = std::size_t(y * n + k / n) * gw + (x * n + k % n);
              if (sm.rate <= 0) {
                f1[g] = f2[g] = 0;
                continue;
              }
              // Path from each source relative to the centre, in a cancellation-free form:
              // |x - p| - |x| = (|p|^2 - 2 x.p) / (|x - p| + |x|).
              const Eigen::Vector3d xp = sm.xp.cast<double>();
              const double r0 = xp.norm();
              auto rel = [&](const Eigen::Vector3d& p) { return (p.squaredNorm() - 2 * xp.dot(p)) / ((xp - p).norm() + r0); };
              const float amp = float(M_SQRT1_2);
              const double r1 = rel(src.p1), r2 = rel(src.p2);
              f1[g] = sm.field * std::polar(amp, float(src.k * r1));
              f2[g] = sm.field * std::polar(amp, float(src.k * r2));
              vis[g] = float(src.visibility * coherence(r1 - r2));
            }
        pupil.apply(f1);
        pupil.apply(f2);
        for (int f : by_tilt.at(tilt)) {
          const std::complex<float> piston = std::polar(1.0f, float(proj.phase_for_piston(res.mirror[f].piston_m)));
          for (int y = 0; y < H; ++y)
            for (int x = 0; x < W; ++x) {
              double sum = 0;
              for (int k = 0; k < nss; ++k) {
                const std::size_t g = std::size_t(y * n + k / n) * gw + (x * n + k % n);
                const std::complex<float> a = f1[g], b = f2[g];
                sum += std::norm(a) + std::norm(b) + 2.0f * vis[g] * (a * std::conj(b) * piston).real();
              }
              rate[c][f](x, y) = float(sum / nss);
            }
        }
      });
    });
    progress.add(2L * F);
  }
  for (int f = 0; f < F && !speckle.enabled; ++f) {
    calib::FringeSources src = calib::fringe_sources(proj, res.mirror[f].tilt_rad, res.mirror[f].piston_m);
    src.k = k_laser;
    const Eigen::Vector3d d21 = src.p2 - src.p1;
    for (int c = 0; c < 2; ++c) {
      arena.execute([&] {
        tbb::parallel_for(0, H, [&](int y) {
          for (int x = 0; x < W; ++x) {
            double sum = 0;
            const Sample* s = &samples[c][(std::size_t(y) * W + x) * nss];
            for (int k = 0; k < nss; ++k) {
              if (s[k].rate <= 0) continue;
              const Eigen::Vector3d xp = s[k].xp.cast<double>();
              const double dpath = 2.0 * xp.dot(d21) / ((xp - src.p1).norm() + (xp - src.p2).norm());
              const double vis = src.visibility * coherence(dpath);
              sum += double(s[k].rate) * (1.0 + vis * std::cos(src.k * dpath + src.phase0));
            }
            rate[c][f](x, y) = float(sum / nss);
          }
        });
      });
      progress.add();
    }
  }
  if (scene.sun.enabled)
    for (int c = 0; c < 2; ++c)
      for (auto& im : rate[c])
        for (std::size_t i = 0; i < im.size(); ++i) im.data[i] += sun_rate[c].data[i];
  res.timings_ms["shade"] = ms_since(t_shade);

  // 3. One exposure for the stack, then the sensor chain with hashed noise streams.
  const auto t_sensor = Clock::now();
  {
    std::vector<float> all;
    all.reserve(std::size_t(2) * F * W * H);
    for (int c = 0; c < 2; ++c)
      for (const auto& im : rate[c]) all.insert(all.end(), im.data.begin(), im.data.end());
    const std::size_t k = std::min(all.size() - 1,
        std::size_t(std::floor(rig.sensor.autoexposure_percentile / 100.0 * double(all.size() - 1))));
    std::nth_element(all.begin(), all.begin() + k, all.end());
    res.percentile_rate_e_per_s = all[k];
  }
  const double exposure = auto_exposure(rig.sensor, res.percentile_rate_e_per_s);
  const double period = std::max(10e-3, exposure + 2e-3);
  for (int c = 0; c < 2; ++c) {
    auto& out = c == 0 ? res.left : res.right;
    out.assign(F, ImageU16(W, H));
    arena.execute([&] {
      tbb::parallel_for(0, F * H, [&](int fy) {
        const int f = fy / H, y = fy % H;
        for (int x = 0; x < W; ++x) {
          Rng rng(hash_coords({scene.seed, std::uint64_t(c), std::uint64_t(f), std::uint64_t(y), std::uint64_t(x)}));
          out[f](x, y) = expose_pixel(rig.sensor, rate[c][f](x, y), exposure, rng, pixel_fpn(rig.sensor, std::uint64_t(c), x, y));
        }
      });
    });
  }
  res.timings_ms["sensor"] = ms_since(t_sensor);
  if (opt.keep_signal) {
    res.signal[0] = std::move(rate[0]);
    res.signal[1] = std::move(rate[1]);
  }
  progress.finish();

  StackMeta& m = res.meta;
  m.source = "sim";
  m.seed = scene.seed;
  m.width = W;
  m.height = H;
  m.bit_depth = rig.sensor.bit_depth;
  m.exposure_s = exposure;
  m.frame_period_s = period;
  m.wavelength_m = lambda_laser;
  for (int f = 0; f < F; ++f) {
    FrameInfo fi;
    fi.index = f;
    fi.timestamp_s = f * period;
    fi.exposure_s = exposure;
    fi.projector.tilt_rad = proj.patterns[f].tilt_rad;
    fi.projector.piston_m = proj.piston_for_phase(proj.patterns[f].phase_rad);
    fi.projector.frequency_cycles_per_rad = proj.frequency_cycles_per_rad(proj.patterns[f].tilt_rad);
    fi.projector.phase_rad = proj.patterns[f].phase_rad;
    m.frames.push_back(fi);
  }
  m.extra = {{"scene", scene.file},
             {"rig", rig.name},
             {"supersampling", n},
             {"speckle", speckle.enabled},
             {"laser_wavelength_nm", lambda_laser * 1e9},
             {"telecentric", rig.telecentric},
             {"brightest_rate_e_per_s", res.percentile_rate_e_per_s}};
  if (scene.sun.enabled)
    m.extra["sun"] = {{"direction_to_sun_world", {to_sun.x(), to_sun.y(), to_sun.z()}},
                      {"spectrum", scene.sun.spectrum},
                      {"scale", scene.sun.scale},
                      {"in_band_irradiance_on_axis_w_m2", sun_table.empty() ? 0.0 : sun_table[0]}};
  res.calib = calib::calibration_from_rig(rig);
  res.timings_ms["total"] = ms_since(t_start);
  return res;
}

void write_stack(const std::filesystem::path& dir, const scenes::Scene& scene, const RenderResult& r) {
  OutputDir out(dir);
  write_stack_frames(out.tmp(), r.meta, r.left, r.right);
  calib::write_calibration(out / "calib.yaml", r.calib);
  const std::filesystem::path truth = out / "truth";
  std::filesystem::create_directories(truth);
  const char* names[2] = {"left", "right"};
  for (int c = 0; c < 2; ++c) {
    const CameraTruth& t = r.truth[c];
    const std::string s = names[c];
    write_exr(truth / ("depth_" + s + ".exr"), t.depth, "Z");
    write_exr(truth / ("normals_" + s + ".exr"), {&t.nx, &t.ny, &t.nz}, {"X", "Y", "Z"});
    write_png16(truth / ("object_id_" + s + ".png"), t.object_id);
    write_png16(truth / ("material_id_" + s + ".png"), t.material_id);
    write_png8(truth / ("valid_" + s + ".png"), t.valid);
  }
  nlohmann::json poses;
  poses["frame"] = "world";
  poses["world_from_rig"] = pose_to_json(scene.world_from_left());
  poses["world_from_device"] = pose_to_json(scene.world_from_device);
  poses["left_from_right"] = pose_to_json(scene.world_from_left().inverse() * scene.world_from_right());
  poses["left_from_projector"] = pose_to_json(scene.world_from_left().inverse() * scene.world_from_projector());
  nlohmann::json objs = nlohmann::json::array();
  for (const auto& o : scene.objects)
    objs.push_back({{"name", o.name}, {"id", o.id}, {"type", o.type}, {"material", o.material},
                    {"world_from_object", pose_to_json(o.world_from_object)}});
  poses["objects"] = objs;
  nlohmann::json frames = nlohmann::json::array();
  for (const auto& f : r.meta.frames)
    frames.push_back({{"index", f.index}, {"time_s", f.timestamp_s + 0.5 * f.exposure_s},
                      {"world_from_rig", pose_to_json(scene.world_from_left())}});
  poses["frames"] = frames;
  write_json(truth / "poses.json", poses);
  nlohmann::json mats = nlohmann::json::array();
  for (std::size_t i = 0; i < scene.materials.size(); ++i)
    mats.push_back({{"id", i + 1}, {"name", scene.materials[i].name}});
  write_json(truth / "materials.json", mats);
  nlohmann::json mirror = nlohmann::json::array();
  for (std::size_t f = 0; f < r.mirror.size(); ++f) {
    const MirrorFrame& m = r.mirror[f];
    mirror.push_back({{"index", f},
                      {"commanded", {{"tilt_rad", m.commanded_tilt_rad}, {"piston_m", m.commanded_piston_m}}},
                      {"true", {{"tilt_rad", m.tilt_rad}, {"piston_m", m.piston_m}}}});
  }
  write_json(truth / "mirror.json", {{"frames", mirror},
                                     {"note", "MEMS mirror per frame: commanded (as in stack.json) and true state"}});
  write_text_atomic(truth / "scene.yaml", scenes::resolved_yaml(scene));
  out.commit();
}

}  // namespace sltwin::sim
