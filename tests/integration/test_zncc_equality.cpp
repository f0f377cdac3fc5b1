// The fast ZNCC engine against the scalar reference, on a rendered stack with depth edges, on
// every ISA path this CPU supports (forced by option).
#include <catch2/catch.hpp>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "sltwin/recon/zncc.h"
#include "support/match_compare.h"
#include "sltwin/scenes/scene.h"
#include "sltwin/sim/render.h"

using namespace sltwin;
using namespace sltwin::recon;

TEST_CASE("fast ZNCC equals the reference on every ISA path") {
  // The mockup's geometry with matte materials, so that the comparison has depth edges and a
  // large matched area whatever the demo scene's materials are.
  const std::filesystem::path file = std::filesystem::path(SLTWIN_TEST_TMP) / "equality_mockup.yaml";
  std::filesystem::create_directories(file.parent_path());
  std::ofstream(file) << "seed: 7\nrig:\n  camera: " << SLTWIN_DATA_DIR << "/calib/prototype.yaml\n" << R"(objects:
  - name: background
    type: plane
    size: [0.8, 0.8]
    pose: {position: [0.0, 0.0, 0.95]}
    material: white_panel
  - name: adapter_ring
    type: ring
    outer_radius: 0.06
    inner_radius: 0.05
    height: 0.03
    pose: {position: [-0.03, -0.02, 0.92], rotation_deg: [8, -12, 0]}
    material: grey_plastic
  - name: pyramid_marker
    type: pyramid
    base: 0.04
    height: 0.03
    pose: {position: [0.055, -0.04, 0.94], rotation_deg: [0, 0, 20]}
    material: white_plastic
  - name: cube
    type: box
    size: [0.1, 0.1, 0.1]
    pose: {position: [0.03, 0.05, 0.78], rotation_deg: [25, 35, 10]}
    material: composite
)";
  const auto scene = scenes::load_scene(file.string());
  sim::RenderOptions ro;
  ro.progress = false;
  const sim::RenderResult r = sim::render(scene, ro);
  ReconOptions opt;
  const auto rect = calib::rectify(r.calib, opt.rectify);
  const auto [dmin, dmax] = disparity_window(r.calib, rect, opt);
  const int max_dn = (1 << r.meta.bit_depth) - 1;
  const NormalizedStack L = rectify_normalize(r.left, max_dn, r.calib.left, rect.R1, rect.P1, rect.width,
                                              rect.height, opt.min_modulation_dn);
  const NormalizedStack R = rectify_normalize(r.right, max_dn, r.calib.right, rect.R2, rect.P2, rect.width,
                                              rect.height, opt.min_modulation_dn);
  // The vectorised rectify+normalise equals the plain loop on every ISA path (on AVX-512 both
  // its 16-pixel permute groups and its scalar fallback run: the table has both kinds).
  const RemapLut lut = make_remap_lut(r.calib.left, rect.R1, rect.P1, rect.width, rect.height);
  long vector_groups = 0;
  for (int b : lut.group_base) vector_groups += b >= 0;
  CHECK(vector_groups > long(lut.group_base.size()) * 9 / 10);
  CHECK(vector_groups < long(lut.group_base.size()));
  const NormalizedStack plain = rectify_normalize(r.left, max_dn, lut, opt.min_modulation_dn, false);
  for (Isa isa : {Isa::Portable, Isa::Avx2, Isa::Avx512}) {
    if (!isa_supported(isa)) continue;
    INFO("rectify+normalise isa " << isa_name(isa));
    const NormalizedStack a = rectify_normalize(r.left, max_dn, lut, opt.min_modulation_dn, true, isa_name(isa));
    const NormalizedStack& b = plain;
    REQUIRE(a.valid.size() == b.valid.size());
    long differ = 0;
    for (std::size_t i = 0; i < a.valid.size(); ++i) differ += a.valid[i] != b.valid[i];
    CHECK(differ <= long(a.valid.size() / 100000));  // threshold ties only
    double worst = 0;
    for (std::size_t i = 0; i < a.data.size(); ++i)
      if (a.valid[i / a.stride] && b.valid[i / b.stride]) worst = std::max(worst, double(std::abs(a.data[i] - b.data[i])));
    CHECK(worst < 1e-5);
  }
  // Saturation in one frame invalidates every rectified pixel that reads the block, on every path.
  {
    std::vector<ImageU16> sat = r.left;
    for (int y = 200; y < 220; ++y)
      for (int x = 240; x < 260; ++x) sat[3](x, y) = (unsigned short)max_dn;
    const NormalizedStack p = rectify_normalize(sat, max_dn, lut, opt.min_modulation_dn, false);
    long lost = 0;
    for (std::size_t i = 0; i < p.valid.size(); ++i) lost += plain.valid[i] && !p.valid[i];
    CHECK(lost >= 300);  // about the 20 x 20 block, less its own invalid pixels
    for (Isa isa : {Isa::Portable, Isa::Avx2, Isa::Avx512}) {
      if (!isa_supported(isa)) continue;
      INFO("saturation, isa " << isa_name(isa));
      const NormalizedStack a = rectify_normalize(sat, max_dn, lut, opt.min_modulation_dn, true, isa_name(isa));
      long differ = 0;
      for (std::size_t i = 0; i < a.valid.size(); ++i) differ += a.valid[i] != p.valid[i];
      CHECK(differ <= long(a.valid.size() / 100000));
    }
  }
  const MatchResult ref = match_reference(L, R, dmin, dmax, opt);
  REQUIRE(ref.matched > 100000);
  int paths = 0;
  for (Isa isa : {Isa::Portable, Isa::Avx2, Isa::Avx512}) {
    if (!isa_supported(isa)) {
      WARN("ISA " << isa_name(isa) << " not supported here: path not tested");
      continue;
    }
    ++paths;
    INFO("isa " << isa_name(isa));
    const MatchResult f = match_fast(L, R, dmin, dmax, opt, isa);
    const auto agree = test::compare_disparities(ref.disparity, f.disparity);
    CHECK(agree.same_fraction >= 0.999);
    CHECK(agree.worst_subpixel <= 1e-3);
    CHECK(f.candidates == ref.candidates);
  }
  CHECK(paths >= 1);

  // The whole pipeline: the fused fast path (rectification inside the row loop, median and
  // points per row) against the unfused fast path and the reference, on every ISA.
  Stack stack;
  stack.meta = r.meta;
  stack.left = r.left;
  stack.right = r.right;
  const ReconPlan plan = make_plan(r.calib, opt);
  ReconOptions refo = opt;
  refo.engine = "reference";
  const ReconResult rref = reconstruct(stack, plan, refo);
  // Bit-identical whatever the thread count.
  {
    ReconOptions o1 = opt, o2 = opt;
    o1.threads = 1;
    o2.threads = 2;
    const ReconResult a = reconstruct(stack, plan, o1), b = reconstruct(stack, plan, o2);
    auto same_bits = [](const ImageF& x, const ImageF& y) {
      return x.data.size() == y.data.size() &&
             std::memcmp(x.data.data(), y.data.data(), x.data.size() * sizeof(float)) == 0;
    };
    CHECK(same_bits(a.disparity_raw, b.disparity_raw));
    CHECK(same_bits(a.disparity, b.disparity));
    CHECK(same_bits(a.X, b.X));
    CHECK(same_bits(a.Z, b.Z));
    CHECK(same_bits(a.depth, b.depth));
    CHECK(a.counts == b.counts);
  }
  for (Isa isa : {Isa::Portable, Isa::Avx2, Isa::Avx512}) {
    if (!isa_supported(isa)) continue;
    for (bool fuse : {true, false}) {
      INFO("pipeline, isa " << isa_name(isa) << (fuse ? ", fused" : ", unfused"));
      ReconOptions fo = opt;
      fo.isa = isa_name(isa);
      fo.fuse = fuse;
      const ReconResult rf = reconstruct(stack, plan, fo);
      CHECK(rf.engine.find(fuse ? "-fused" : "") != std::string::npos);
      CHECK(rf.counts["valid_left"] == rref.counts["valid_left"]);
      CHECK(rf.counts["valid_right"] == rref.counts["valid_right"]);
      CHECK(rf.counts["candidates"] == rref.counts["candidates"]);
      const auto raw = test::compare_disparities(rref.disparity_raw, rf.disparity_raw);
      CHECK(raw.same_fraction >= 0.999);
      CHECK(raw.worst_subpixel <= 1e-3);
      const auto med = test::compare_disparities(rref.disparity, rf.disparity);
      CHECK(med.same_fraction >= 0.999);
      long both = 0, one = 0;
      double worst_mm = 0;
      for (std::size_t i = 0; i < rf.depth.size(); ++i) {
        const float a = rref.depth.data[i], b = rf.depth.data[i];
        if (a > 0 && b > 0) {
          ++both;
          worst_mm = std::max(worst_mm, 1e3 * std::abs(double(a) - b));
        } else if (a > 0 || b > 0) {
          ++one;
        }
      }
      CHECK(both > 100000);
      CHECK(one <= both / 1000);
      CHECK(worst_mm < 0.05);  // 1e-3 px of subpixel disagreement is ~0.02 mm at 1 m
    }
  }

  // --normalize group: the same groups' normalisation on the plain loop and every vector path,
  // and the whole pipeline on every ISA, fused and unfused, against the reference engine.
  {
    const FrameGroups groups = frame_groups(r.meta, "stack.json");
    REQUIRE(groups.count() >= 2);
    const NormalizedStack gp = rectify_normalize(r.left, max_dn, lut, opt.min_modulation_dn, false, "auto", &groups);
    long kept = 0;
    for (std::size_t i = 0; i < gp.valid.size(); ++i) kept += gp.valid[i];
    CHECK(kept > long(gp.valid.size()) / 2);
    for (Isa isa : {Isa::Portable, Isa::Avx2, Isa::Avx512}) {
      if (!isa_supported(isa)) continue;
      INFO("group normalisation, isa " << isa_name(isa));
      const NormalizedStack a = rectify_normalize(r.left, max_dn, lut, opt.min_modulation_dn, true, isa_name(isa), &groups);
      long differ = 0;
      for (std::size_t i = 0; i < a.valid.size(); ++i) differ += a.valid[i] != gp.valid[i];
      CHECK(differ <= long(a.valid.size() / 100000));
      double worst = 0;
      for (std::size_t i = 0; i < a.data.size(); ++i)
        if (a.valid[i / a.stride] && gp.valid[i / gp.stride]) worst = std::max(worst, double(std::abs(a.data[i] - gp.data[i])));
      CHECK(worst < 1e-5);
    }
    ReconOptions go = opt;
    go.normalize = "group";
    ReconOptions gref = go;
    gref.engine = "reference";
    const ReconResult g0 = reconstruct(stack, plan, gref);
    CHECK(g0.groups.count() == groups.count());
    CHECK(g0.counts["matched"].get<long>() > 100000);
    // Not the stack normalisation under another name.
    CHECK(test::compare_disparities(rref.disparity_raw, g0.disparity_raw).worst_subpixel > 1e-4);
    for (Isa isa : {Isa::Portable, Isa::Avx2, Isa::Avx512}) {
      if (!isa_supported(isa)) continue;
      for (bool fuse : {true, false}) {
        INFO("group normalisation pipeline, isa " << isa_name(isa) << (fuse ? ", fused" : ", unfused"));
        ReconOptions fo = go;
        fo.isa = isa_name(isa);
        fo.fuse = fuse;
        const ReconResult rf = reconstruct(stack, plan, fo);
        CHECK(rf.counts["valid_left"] == g0.counts["valid_left"]);
        CHECK(rf.counts["candidates"] == g0.counts["candidates"]);
        const auto raw = test::compare_disparities(g0.disparity_raw, rf.disparity_raw);
        CHECK(raw.same_fraction >= 0.999);
        CHECK(raw.worst_subpixel <= 1e-3);
      }
    }
  }

  // Gross-error detection: a window longer than the code's unique window, allowed. The second
  // peaks, and so the matches rejected as ambiguous, agree across engines, ISAs and paths.
  ReconOptions amb = opt;
  amb.z_min_m = 0.3;  // the scene at 0.78 to 0.95 m then has its code's repeat inside the window
  amb.z_max_m = 1.0;
  amb.allow_ambiguous = true;
  amb.code_cycles_per_rad = frame_frequencies(r.meta);
  const CodeCheck cc = check_code_window(r.calib, amb, "calib.yaml");
  REQUIRE(cc.exceeded);
  const ReconPlan aplan = make_plan(r.calib, amb);
  ReconOptions aref = amb;
  aref.engine = "reference";
  const ReconResult dref = reconstruct(stack, aplan, aref);
  CHECK(dref.ambiguity_segment_px == cc.code.segment_px);
  const long amb_ref = dref.counts["ambiguous"].get<long>(), cand = dref.counts["candidates"].get<long>();
  CHECK(amb_ref > cand / 100);
  for (Isa isa : {Isa::Portable, Isa::Avx2, Isa::Avx512}) {
    if (!isa_supported(isa)) continue;
    for (bool fuse : {true, false}) {
      INFO("gross-error detection, isa " << isa_name(isa) << (fuse ? ", fused" : ", unfused"));
      ReconOptions fo = amb;
      fo.isa = isa_name(isa);
      fo.fuse = fuse;
      const ReconResult rf = reconstruct(stack, aplan, fo);
      CHECK(rf.ambiguity_segment_px == dref.ambiguity_segment_px);
      CHECK(std::abs(rf.counts["ambiguous"].get<long>() - amb_ref) <= cand / 1000);
      CHECK(test::compare_disparities(dref.disparity_raw, rf.disparity_raw).same_fraction >= 0.999);
    }
  }
}
