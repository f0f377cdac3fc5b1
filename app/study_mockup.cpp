// `sltwin study mockup` (paper Fig. 5 and 7): the satellite mockup (MLI blanket, brushed-
// aluminium cube, adapter ring in glossy paint, pyramid marker) rendered, reconstructed and
// drawn depth-coloured; per object, how much of it the 3D image holds.
#include <algorithm>
#include <cmath>

#include "study_core.h"
#include "sltwin/core/error.h"
#include "sltwin/sim/render.h"

namespace sltwin::app {

namespace {
using nlohmann::json;

class MockupStudy final : public Study {
 public:
  std::string name() const override { return "mockup"; }
  std::string title() const override { return "the satellite mockup in 3D: depth-coloured reconstruction and what each part returns (paper Fig. 5, 7)"; }
  std::string default_scene() const override { return "satellite_mockup.yaml"; }

  void quick_sizes() override { captures_ = 1; }
  std::unique_ptr<Study> clone() const override { return std::make_unique<MockupStudy>(*this); }

  void read(const YamlReader& cfg) override {
    cfg.opt("captures", captures_);
    cfg.opt("good_fraction_of_distance", good_);
    cfg.opt("min_coverage_visible", visible_);
    cfg.opt("image_step", step_);
  }
  void validate(const YamlReader& cfg) override {
    if (captures_ < 1 || captures_ > 20) cfg.fail("captures", "must be in [1, 20]");
    if (!(good_ > 0 && good_ <= 0.1)) cfg.fail("good_fraction_of_distance", "must be in (0, 0.1]");
    if (!(visible_ > 0 && visible_ <= 1)) cfg.fail("min_coverage_visible", "must be in (0, 1]");
    if (step_ < 1 || step_ > 16) cfg.fail("image_step", "must be in [1, 16] px");
  }
  json resolved() const override {
    return {{"captures", captures_}, {"good_fraction_of_distance", good_}, {"min_coverage_visible", visible_}, {"image_step", step_}};
  }

  std::vector<StudyPoint> plan(const BaseScene& base, std::uint64_t seed) const override {
    std::vector<StudyPoint> pts;
    for (int k = 0; k < captures_; ++k)
      pts.push_back({"capture" + std::to_string(k), {{"capture", k}}, base.text_with({{"seed", YAML::Node(seed + std::uint64_t(k))}})});
    return pts;
  }

  json compute(const StudyPoint& p, const BaseScene& base, int threads) const override {
    const scenes::Scene scene = base.load(p.scene_text, p.id);
    if (scene.has_motion()) throw InputError(base.path(), "motion", "the mockup study renders a still scene");
    sim::RenderResult r = render_point(scene, threads);
    const sim::CameraTruth& tr = r.truth[0];
    const ImageU16 frame0 = r.left.front();
    const int bits = r.meta.bit_depth;
    const recon::ReconResult rec = recon::reconstruct(sim::take_stack(r), r.calib, recon_options(scene, threads));
    const int w = tr.depth.width, h = tr.depth.height;
    json rows = json::array();
    // Per object: its pixels in the left image that both cameras see with one true depth
    // (truth.valid), the fraction of them with a depth within good x distance, the RMS error.
    for (const auto& o : scene.objects) {
      long n = 0, good = 0, any = 0;
      double se = 0;
      for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
          if (tr.object_id(x, y) != o.id || !tr.valid(x, y)) continue;
          ++n;
          const double z = rec.depth(x, y), zt = tr.depth(x, y);
          if (!(z > 0)) continue;
          ++any;
          if (std::abs(z - zt) <= good_ * zt) {
            ++good;
            se += (z - zt) * (z - zt);
          }
        }
      rows.push_back({{"kind", "object"},
                      {"capture", p.params["capture"]},
                      {"object", o.name},
                      {"material", o.material},
                      {"pixels", double(n)},
                      {"coverage", n ? double(good) / double(n) : std::nan("")},
                      {"valid_fraction", n ? double(any) / double(n) : std::nan("")},
                      {"depth_rms_um", good ? 1e6 * std::sqrt(se / double(good)) : std::nan("")}});
    }
    // The images of the first capture: reconstructed depth (NaN where none) and the raw frame,
    // every image_step-th pixel.
    if (p.params["capture"] == 0) {
      json depth = json::array(), raw = json::array();
      std::vector<double> zs, vs;
      for (int y = 0; y < h; y += step_) {
        json dr = json::array(), rr = json::array();
        for (int x = 0; x < w; x += step_) {
          const double z = rec.depth(x, y);
          dr.push_back(z > 0 ? json(z) : json(nullptr));
          if (z > 0) zs.push_back(z);
          rr.push_back(double(frame0(x, y)) / double((1 << bits) - 1));
          vs.push_back(rr.back().get<double>());
        }
        depth.push_back(dr);
        raw.push_back(rr);
      }
      // The colour range: the 1st to 99th percentile of the depths (a few gross errors do not
      // stretch it).
      std::sort(zs.begin(), zs.end());
      const double zmin = zs.empty() ? 0.0 : zs[zs.size() / 100], zmax = zs.empty() ? 1.0 : zs[zs.size() - 1 - zs.size() / 100];
      std::sort(vs.begin(), vs.end());
      const double v99 = vs.empty() ? 1.0 : std::max(vs[vs.size() - 1 - vs.size() / 100], 1e-6);
      rows.push_back({{"kind", "images"}, {"capture", 0}, {"depth_m", depth}, {"raw", raw}, {"depth_min_m", zmin}, {"depth_max_m", zmax},
                      {"raw_p99", v99}});
    }
    return rows;
  }

  StudySummary summarize(const std::vector<json>& rows) const override {
    StudySummary out;
    std::vector<std::string> names;
    for (const json& r : rows)
      if (r["kind"] == "object" && std::find(names.begin(), names.end(), r["object"].get<std::string>()) == names.end())
        names.push_back(r["object"].get<std::string>());
    auto mean = [&](const std::string& obj, const char* key) {
      double s = 0;
      int n = 0;
      for (const json& r : rows)
        if (r["kind"] == "object" && r["object"] == obj && r[key].is_number()) s += r[key].get<double>(), ++n;
      return n ? s / n : std::nan("");
    };
    std::vector<double> idx, cov;
    for (std::size_t i = 0; i < names.size(); ++i) {
      const double c = mean(names[i], "coverage");
      out.values["coverage_" + names[i]] = c;
      out.values["depth_rms_um_" + names[i]] = mean(names[i], "depth_rms_um");
      out.values["visible_" + names[i]] = std::isfinite(c) && c >= visible_ ? 1 : 0;
      out.doc["coverage_" + names[i]] = "fraction of " + names[i] + "'s pixels seen by both cameras whose depth is within good_fraction_of_distance of the truth";
      out.doc["depth_rms_um_" + names[i]] = "RMS depth error of those pixels (um)";
      out.doc["visible_" + names[i]] = "1 when its coverage reaches min_coverage_visible";
      idx.push_back(double(i));
      cov.push_back(c);
    }
    for (const json& r : rows) {
      if (r["kind"] != "images") continue;
      auto grid = [](const json& a) {
        std::vector<std::vector<double>> g;
        for (const auto& row : a) {
          std::vector<double> v;
          for (const auto& x : row) v.push_back(x.is_number() ? x.get<double>() : std::nan(""));
          g.push_back(v);
        }
        return g;
      };
      Plot d{"depth.png", "Reconstructed depth, left camera (paper Fig. 7)", "x (px)", "y (px)", false, false, {}, {}, {}};
      d.image = {grid(r["depth_m"]), "turbo_r", "depth (m)", r["depth_min_m"].get<double>(), r["depth_max_m"].get<double>(), step_};
      Plot f{"frame.png", "Raw left frame 0 (the fringe pattern on the mockup, paper Fig. 5)", "x (px)", "y (px)", false, false, {}, {}, {}};
      f.image = {grid(r["raw"]), "gray", "signal (fraction of full scale; white at the 99th percentile)", 0.0,
                 r["raw_p99"].get<double>(), step_};
      out.plots.push_back(d);
      out.plots.push_back(f);
    }
    Plot c{"coverage.png", "Coverage per part", "part (see the table)", "coverage", false, false, {}, {}, {}};
    c.series.push_back({"twin", idx, cov, {}, "o"});
    c.hlines.push_back({visible_, "visible from here"});
    out.plots.push_back(c);
    auto seen = [&](const std::string& n) {
      const double v = out.values.contains("coverage_" + n) ? out.values["coverage_" + n].get<double>() : std::nan("");
      return std::isfinite(v) ? format_number(100 * v, 3) + " % of its pixels" : std::string("not in the scene");
    };
    out.paper.push_back({"adapter ring visible in the 3D image (Fig. 7)", "visible", seen("adapter_ring"), std::nan("")});
    out.paper.push_back({"pyramid marker visible (Fig. 7)", "visible", seen("pyramid_marker"), std::nan("")});
    out.paper.push_back({"brushed-aluminium cube (Fig. 7)", "visible", seen("cube"), std::nan("")});
    out.paper.push_back({"MLI blanket, turned 20 deg (Table II: > 10 deg off axis)", "limited, from 10 deg", seen("background"), std::nan("")});
    std::string parts;
    for (std::size_t i = 0; i < names.size(); ++i) parts += (i ? ", " : "") + std::to_string(i) + " " + names[i];
    out.notes_md = "- One still capture of the base scene (satellite_mockup.yaml: speckle, the library materials, interreflection), "
                   "reconstructed with the true calibration; `captures` repeats it with fresh sensor noise.\n"
                   "- Coverage counts the pixels of each part that both cameras see with one true depth (the truth mask) and whose "
                   "reconstructed depth lies within good_fraction_of_distance of the truth.\n"
                   "- Parts on the coverage plot: " + parts + ".";
    return out;
  }

 private:
  int captures_ = 1;
  double good_ = 0.01, visible_ = 0.5;
  int step_ = 2;
};
}  // namespace

std::unique_ptr<Study> make_mockup_study() { return std::make_unique<MockupStudy>(); }

}  // namespace sltwin::app
