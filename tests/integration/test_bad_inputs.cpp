// The bad-input corpus (tests/bad_inputs/*.yaml): every case exits 2, names the file and the
// field or line, and changes nothing: the case directory (its inputs, any user files at --out) is
// the same, entry for entry and byte for byte, before and after the run.
#include <catch2/catch.hpp>
#include <fcntl.h>
#include <unistd.h>
#include <sys/stat.h>
#include <yaml-cpp/yaml.h>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <thread>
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
// Every entry under dir (the file's bytes, a link's target, a FIFO as such), for the
// before-and-after comparison; `skip` is the harness's own stderr capture.
std::map<std::string, std::string> snapshot(const fs::path& dir, const fs::path& skip) {
  std::map<std::string, std::string> out;
  for (auto it = fs::recursive_directory_iterator(dir); it != fs::recursive_directory_iterator(); ++it) {
    const fs::path& p = it->path();
    if (p == skip) continue;
    const std::string rel = fs::relative(p, dir).string();
    const fs::file_status st = it->symlink_status();
    if (fs::is_symlink(st)) {
      out[rel] = "link:" + fs::read_symlink(p).string();
    } else if (fs::is_directory(st)) {
      out[rel] = "dir";
    } else if (fs::is_fifo(st)) {
      out[rel] = "fifo";
    } else {
      std::ifstream in(p, std::ios::binary);
      out[rel] = "file:" + std::string(std::istreambuf_iterator<char>(in), {});
    }
  }
  return out;
}

std::vector<fs::path> case_files() {
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(kData + "/tests/bad_inputs"))
    if (e.path().extension() == ".yaml") files.push_back(e.path());
  std::sort(files.begin(), files.end());
  return files;
}
}  // namespace

TEST_CASE("bad-input corpus: exit 2, the file and field named, nothing changed") {
  fs::create_directories(kTmp);
  std::signal(SIGPIPE, SIG_IGN);  // a feeder whose reader left early gets EPIPE, not a signal
  std::set<std::string> names;
  int run = 0;
  for (const fs::path& case_file : case_files()) {
  const YAML::Node cases = YAML::LoadFile(case_file.string());
  REQUIRE(cases.IsSequence());
  for (const YAML::Node& c : cases) {
    const std::string name = c["name"].as<std::string>();
    INFO("case " << name << " (" << case_file.filename().string() << ")");
    REQUIRE(names.insert(name).second);
    const fs::path dir = kTmp / name, out = dir / "out";
    fs::remove_all(dir);
    fs::create_directories(dir);
    auto subst = [&](const std::string& s) {
      return replace_all(replace_all(replace_all(s, "{data}", kData), "{dir}", dir.string()), "{out}", out.string());
    };
    if (c["mkdir"])  // directories made first (a directory where a file is expected, user data at --out)
      for (const YAML::Node& d : c["mkdir"]) fs::create_directories(dir / d.as<std::string>());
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
    if (c["copy"])  // DEST: SOURCE, a file copied in ({data} substituted)
      for (const auto& kv : c["copy"]) {
        fs::create_directories((dir / kv.first.as<std::string>()).parent_path());
        fs::copy_file(subst(kv.second.as<std::string>()), dir / kv.first.as<std::string>());
      }
    if (c["symlink"])  // LINK: TARGET (the target as written, {dir} substituted)
      for (const auto& kv : c["symlink"]) {
        fs::create_directories((dir / kv.first.as<std::string>()).parent_path());
        fs::create_symlink(subst(kv.second.as<std::string>()), dir / kv.first.as<std::string>());
      }
    // FIFOs: `fifo: [NAME]` has no writer (the reader must give up); `feed: {NAME: TEXT}` makes
    // a FIFO that a thread fills with TEXT, then closes.
    std::vector<std::thread> feeders;
    if (c["fifo"])
      for (const YAML::Node& f : c["fifo"]) REQUIRE(::mkfifo((dir / f.as<std::string>()).c_str(), 0644) == 0);
    if (c["feed"])
      for (const auto& kv : c["feed"]) {
        const fs::path f = dir / kv.first.as<std::string>();
        REQUIRE(::mkfifo(f.c_str(), 0644) == 0);
        feeders.emplace_back([f, text = subst(kv.second.as<std::string>())] {
          std::ofstream(f, std::ios::binary) << text;  // blocks until a reader opens it
        });
      }
    const std::string must_name = c["names"] ? c["names"].as<std::string>() : first;
    const fs::path errf = dir / "stderr.txt";
    const auto before = snapshot(dir, errf);
    const std::string args = subst(c["command"].as<std::string>());
    // memcap: the release suite's guard that a case fails instead of swapping or hanging:
    // 4 GiB of address space and 20 s (timeout's 124 or a signal is not the 2 asked for).
    const bool memcap = c["memcap"] && c["memcap"].as<bool>();
    sltwin::test::Run r{};
    if (memcap) {
      const std::string cmd = "ulimit -v 4194304; exec timeout 20 " + std::string(SLTWIN_EXE) + " " + args + " >/dev/null 2>" + errf.string();
      const int st = std::system(cmd.c_str());
      std::ifstream in(errf);
      r = {WIFEXITED(st) ? WEXITSTATUS(st) : -1, std::string(std::istreambuf_iterator<char>(in), {})};
    } else {
      r = sltwin::test::run_sltwin(dir, args, false);
    }
    // A feeder whose FIFO was never opened (the command refused it unread) is released here.
    for (std::thread& t : feeders) {
      for (const auto& kv : c["feed"]) {
        const int fd = ::open((dir / kv.first.as<std::string>()).c_str(), O_RDONLY | O_NONBLOCK);
        if (fd >= 0) ::close(fd);
      }
      t.join();
    }
    INFO("command: " << (memcap ? "(memcap) " : "") << args << "\nstderr: " << r.err);
    CHECK(r.code == 2);
    if (!must_name.empty()) CHECK(r.err.find(must_name) != std::string::npos);
    for (const YAML::Node& e : c["expect"]) CHECK(r.err.find(e.as<std::string>()) != std::string::npos);
    const auto after = snapshot(dir, errf);
    for (const auto& [k, v] : before) {
      INFO("entry " << k);
      CHECK(after.count(k) == 1);
      if (after.count(k)) CHECK((after.at(k) == v));
    }
    for (const auto& [k, v] : after) {
      INFO("entry " << k << " is new");
      CHECK(before.count(k) == 1);
    }
    ++run;
  }
  }
  INFO(run << " cases");
  CHECK(run >= 60);
}
