// `sltwin dataset`: randomized samples with truth and a manifest; deterministic per seed
// whatever the thread count, resumable, and bad input refused before anything is written.
#include <catch2/catch.hpp>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>

#include "support/cli_run.h"

namespace fs = std::filesystem;
using nlohmann::json;

namespace {
const fs::path kTmp = fs::path(SLTWIN_TEST_TMP) / "dataset";
const std::string kConfig = std::string(SLTWIN_DATA_DIR) + "/scenes/datasets/default.yaml";

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

sltwin::test::Run dataset(const std::string& args) { return sltwin::test::run_sltwin(kTmp, "dataset " + args, false); }

// A small config with absolute paths (the default one's are relative to scenes/datasets/).
// Keys in `extra` replace the defaults of the same name.
std::string small_config(const std::string& extra, const std::string& model = "") {
  const std::string data = SLTWIN_DATA_DIR;
  std::string m = model.empty() ? "{type: mesh, file: " + data + "/scenes/models/torus.gltf}" : model;
  std::string s = "camera: " + data + "/calib/prototype.yaml\nmodels:\n  - " + m + "\n";
  if (extra.find("materials:") == std::string::npos) s += "materials: [white_plastic]\n";
  if (extra.find("render:") == std::string::npos) s += "render: {supersampling: 1}\n";
  return s + extra;
}

std::vector<json> manifest(const fs::path& dir) {
  std::vector<json> out;
  std::istringstream in(slurp(dir / "manifest.jsonl"));
  for (std::string line; std::getline(in, line);) out.push_back(json::parse(line));
  return out;
}
}  // namespace

TEST_CASE("dataset: samples with truth, the same bytes for 1 and 2 threads, resumable, seed-dependent") {
  fs::create_directories(kTmp);
  const fs::path a = kTmp / "a", b = kTmp / "b", c = kTmp / "c";
  for (const auto& d : {a, b, c}) fs::remove_all(d);
  const int n = 6;
  const sltwin::test::Run ra = dataset(kConfig + " --quick --count " + std::to_string(n) + " --threads 1 --out " + a.string());
  INFO(ra.err);
  REQUIRE(ra.code == 0);
  CHECK(ra.err.find("ETA") != std::string::npos);
  const std::vector<json> m = manifest(a);
  REQUIRE(m.size() == std::size_t(n));
  std::set<std::string> models, materials;
  for (int k = 0; k < n; ++k) {
    const json& l = m[std::size_t(k)];
    INFO(l.dump());
    CHECK(l["index"] == k);
    CHECK(l["frames"] == 15);
    const fs::path stack = a / l["stack"].get<std::string>();
    CHECK(fs::exists(stack / "stack.json"));
    CHECK(fs::exists(stack / "calib.yaml"));
    CHECK(fs::exists(stack / "left" / "014.png"));
    CHECK(fs::exists(stack / "right" / "014.png"));
    CHECK(fs::exists(a / l["truth"].get<std::string>() / "scene.yaml"));
    REQUIRE(l["objects"].size() >= 1);
    REQUIRE(l["objects"].size() <= 3);
    for (const json& o : l["objects"]) {
      models.insert(o["model"].get<std::string>());
      materials.insert(o["material"].get<std::string>());
      CHECK(o["position_m"][2].get<double>() >= 0.5);
      CHECK(o["position_m"][2].get<double>() <= 1.3);
    }
    CHECK(l["moving"] == false);  // the quick section turns motion off
  }
  CHECK(models.size() >= 2);  // randomized, not one template
  CHECK(materials.size() >= 2);

  // Two threads: the same manifest and the same frames, byte for byte.
  const sltwin::test::Run rb = dataset(kConfig + " --quick --count " + std::to_string(n) + " --threads 2 --out " + b.string());
  REQUIRE(rb.code == 0);
  CHECK(slurp(a / "manifest.jsonl") == slurp(b / "manifest.jsonl"));
  for (int k = 0; k < n; ++k) {
    const std::string s = m[std::size_t(k)]["stack"].get<std::string>();
    for (const char* f : {"left/000.png", "right/007.png", "truth/scene.yaml"}) CHECK(slurp(a / s / f) == slurp(b / s / f));
  }

  // Resume: nothing is rendered again; a lost sample (record or stack) is, with the same bytes.
  const std::string frame = slurp(a / "samples" / "000002" / "left" / "003.png");
  const sltwin::test::Run again = dataset(kConfig + " --quick --count " + std::to_string(n) + " --out " + a.string());
  REQUIRE(again.code == 0);
  CHECK(again.err.find("0 samples rendered") != std::string::npos);
  fs::remove(a / "samples" / "000002.json");
  fs::remove_all(a / "samples" / "000004");
  const sltwin::test::Run resumed = dataset(kConfig + " --quick --count " + std::to_string(n) + " --out " + a.string());
  REQUIRE(resumed.code == 0);
  CHECK(resumed.err.find("2 samples rendered") != std::string::npos);
  CHECK(slurp(a / "samples" / "000002" / "left" / "003.png") == frame);
  CHECK(slurp(a / "manifest.jsonl") == slurp(b / "manifest.jsonl"));

  // Worker processes, with the config named by a relative path (the plan records it absolute;
  // every worker must find the same samples): the same manifest.
  const fs::path pool = kTmp / "pool";
  fs::remove_all(pool);
  const std::string rel = fs::relative(kConfig, fs::current_path()).string();
  const sltwin::test::Run rp = dataset(rel + " --quick --count " + std::to_string(n) + " --jobs 2 --out " + pool.string());
  INFO(rp.err);
  REQUIRE(rp.code == 0);
  CHECK(slurp(pool / "manifest.jsonl") == slurp(b / "manifest.jsonl"));
  // --status from the sample files; a sample whose stack is gone is pending, not done.
  fs::remove_all(pool / "samples" / "000001");
  const sltwin::test::Run st = sltwin::test::run_sltwin(kTmp, "dataset --status " + pool.string(), false);
  CHECK(st.err.find(std::to_string(n - 1) + " done, 0 failed, 1 pending") != std::string::npos);

  // Growing the count keeps the first samples: sample k depends on k alone.
  const sltwin::test::Run more = dataset(kConfig + " --quick --count " + std::to_string(n + 1) + " --out " + a.string());
  REQUIRE(more.code == 0);
  CHECK(more.err.find("1 samples rendered") != std::string::npos);
  const std::vector<json> m7 = manifest(a);
  REQUIRE(m7.size() == std::size_t(n + 1));
  CHECK(m7[0] == m[0]);

  // Another seed, another dataset.
  const fs::path cfg = kTmp / "seed2.yaml";
  std::ofstream(cfg) << small_config("seed: 2\n");
  const fs::path cfg1 = kTmp / "seed1.yaml";
  std::ofstream(cfg1) << small_config("seed: 1\n");
  REQUIRE(dataset(cfg.string() + " --count 2 --out " + c.string()).code == 0);
  const fs::path d = kTmp / "d";
  fs::remove_all(d);
  REQUIRE(dataset(cfg1.string() + " --count 2 --out " + d.string()).code == 0);
  CHECK(slurp(c / "manifest.jsonl") != slurp(d / "manifest.jsonl"));
  CHECK(slurp(c / "samples" / "000000" / "left" / "000.png") != slurp(d / "samples" / "000000" / "left" / "000.png"));
}

TEST_CASE("dataset: bad input exits 2, names the file and field, and writes nothing") {
  fs::create_directories(kTmp);
  const fs::path out = kTmp / "bad_out";
  auto bad = [&](const std::string& name, const std::string& body, const std::string& expect, const std::string& extra = " --count 2",
                 bool names_file = true) {
    fs::remove_all(out);
    const fs::path cfg = kTmp / name;
    std::ofstream(cfg) << body;
    const sltwin::test::Run r = dataset(cfg.string() + extra + " --out " + out.string());
    INFO(name << ": " << r.err);
    CHECK(r.code == 2);
    CHECK(r.err.find(expect) != std::string::npos);
    if (names_file) CHECK(r.err.find(cfg.filename().string()) != std::string::npos);
    CHECK(!fs::exists(out));
  };
  bad("typo.yaml", small_config("objectz: [1, 2]\n"), "objectz");
  bad("objects.yaml", small_config("objects: [3, 1]\n"), "objects");
  bad("model_file.yaml", small_config("", "{type: mesh, file: nowhere.gltf}"), "models[0].file");
  bad("model_pose.yaml", small_config("", "{type: box, size: [0.1, 0.1, 0.1], pose: {position: [0, 0, 1]}}"), "models[0].pose");
  bad("model_key.yaml", small_config("", "{type: box, size: [0.1, 0.1, 0.1], sise: 1}"), "sise");
  bad("material.yaml", small_config("materials: [unobtainium]\n"), "unobtainium");
  bad("prob.yaml", small_config("sun: {probability: 1.5}\n"), "probability");
  bad("render.yaml", small_config("render: {supersampling: 0}\n"), "supersampling");
  bad("quick.yaml", small_config("quick: {distance_mm: [1, 2]}\n"), "distance_mm");
  bad("count.yaml", small_config(""), "--count", " --count 0", false);
  bad("count_huge.yaml", small_config(""), "--count", " --count 2000000", false);
}
