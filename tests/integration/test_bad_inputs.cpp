// The bad-input corpus (tests/bad_inputs/cases.yaml): every case exits 2, names the file and the
// field or line, and leaves no output behind.
#include <catch2/catch.hpp>
#include <yaml-cpp/yaml.h>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <string>

#include "support/cli_run.h"

namespace fs = std::filesystem;

namespace {
const fs::path kTmp = fs::path(SLTWIN_TEST_TMP) / "bad_inputs";
const std::string kData = SLTWIN_DATA_DIR;

std::string replace_all(std::string s, const std::string& from, const std::string& to) {
  for (std::size_t at = s.find(from); at != std::string::npos; at = s.find(from, at + to.size())) s.replace(at, from.size(), to);
  return s;
}

nlohmann::json yaml_to_json(const YAML::Node& n) {
  if (n.IsNull()) return nullptr;
  if (n.IsSequence()) {
    nlohmann::json a = nlohmann::json::array();
    for (const YAML::Node& e : n) a.push_back(yaml_to_json(e));
    return a;
  }
  if (n.IsMap()) {
    nlohmann::json o = nlohmann::json::object();
    for (const auto& kv : n) o[kv.first.as<std::string>()] = yaml_to_json(kv.second);
    return o;
  }
  const std::string v = n.as<std::string>();
  try {
    std::size_t used = 0;
    const long long i = std::stoll(v, &used);
    if (used == v.size()) return i;
    const double d = std::stod(v, &used);
    if (used == v.size()) return d;
  } catch (const std::exception&) {
  }
  return v;
}

// A small rendered Stack, made once, copied into the cases that corrupt one.
const fs::path& base_stack() {
  static const fs::path stack = [] {
    const fs::path dir = kTmp / "base";
    fs::remove_all(dir);
    fs::create_directories(dir);
    std::ofstream(dir / "scene.yaml") << "seed: 1\nrig: {camera: " << kData << "/calib/prototype.yaml}\nrender: {supersampling: 1}\n"
                                      << "objects:\n  - {name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, "
                                         "material: white_plastic}\n";
    const sltwin::test::Run r = sltwin::test::run_sltwin(kTmp, "render " + (dir / "scene.yaml").string() + " --out " + (dir / "stack").string());
    if (r.code != 0) throw std::runtime_error("rendering the base stack failed: " + r.err);
    return dir / "stack";
  }();
  return stack;
}
}  // namespace

TEST_CASE("bad-input corpus: exit 2, the file and field named, nothing written") {
  fs::create_directories(kTmp);
  const YAML::Node cases = YAML::LoadFile(kData + "/tests/bad_inputs/cases.yaml");
  REQUIRE(cases.IsSequence());
  std::set<std::string> names;
  int run = 0;
  for (const YAML::Node& c : cases) {
    const std::string name = c["name"].as<std::string>();
    INFO("case " << name);
    REQUIRE(names.insert(name).second);
    const fs::path dir = kTmp / name, out = dir / "out";
    fs::remove_all(dir);
    fs::create_directories(dir);
    auto subst = [&](const std::string& s) {
      return replace_all(replace_all(replace_all(s, "{data}", kData), "{dir}", dir.string()), "{out}", out.string());
    };
    std::string first;
    if (c["files"])
      for (const auto& kv : c["files"]) {
        const std::string f = kv.first.as<std::string>();
        if (first.empty()) first = f;
        fs::create_directories((dir / f).parent_path());
        std::ofstream(dir / f, std::ios::binary) << subst(kv.second.as<std::string>());
      }
    if (c["stack"] && c["stack"].as<bool>()) fs::copy(base_stack(), dir / "stack", fs::copy_options::recursive);
    if (c["remove"])
      for (const YAML::Node& r : c["remove"]) fs::remove_all(dir / r.as<std::string>());
    if (c["overwrite"])  // written after the stack copy: corrupt its files
      for (const auto& kv : c["overwrite"]) std::ofstream(dir / kv.first.as<std::string>(), std::ios::binary) << subst(kv.second.as<std::string>());
    if (c["image"])  // replaced by a generated PNG of [width, height, bits]: a frame that does not fit
      for (const auto& kv : c["image"]) {
        const auto v = kv.second.as<std::vector<int>>();
        REQUIRE(v.size() == 3);
        const cv::Mat m(v[1], v[0], v[2] == 8 ? CV_8UC1 : CV_16UC1, cv::Scalar(100));
        REQUIRE(cv::imwrite((dir / kv.first.as<std::string>()).string(), m));
      }
    if (c["json"])  // a JSON merge patch (RFC 7386) applied to a file: null removes the key
      for (const auto& kv : c["json"]) {
        const fs::path f = dir / kv.first.as<std::string>();
        nlohmann::json j = nlohmann::json::parse(std::ifstream(f));
        j.merge_patch(yaml_to_json(kv.second));
        std::ofstream(f, std::ios::trunc) << j.dump(2);
      }
    const std::string must_name = c["names"] ? c["names"].as<std::string>() : first;
    const sltwin::test::Run r = sltwin::test::run_sltwin(dir, subst(c["command"].as<std::string>()), false);
    INFO("command: " << subst(c["command"].as<std::string>()) << "\nstderr: " << r.err);
    CHECK(r.code == 2);
    if (!must_name.empty()) CHECK(r.err.find(must_name) != std::string::npos);
    for (const YAML::Node& e : c["expect"]) CHECK(r.err.find(e.as<std::string>()) != std::string::npos);
    CHECK(!fs::exists(out));
    ++run;
  }
  INFO(run << " cases");
  CHECK(run >= 60);
}
