#include "sltwin/core/output.h"

#include <fnmatch.h>
#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <cctype>
#include <cerrno>
#include <chrono>
#include <climits>
#include <cstring>
#include <fstream>
#include <mutex>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>

#include "sltwin/core/error.h"

namespace sltwin {

namespace {

using json = nlohmann::json;

// ------------------------------------------------------------------ temporaries

// This host's name as it appears in temporaries: no '-' (the field separator), nothing a file
// name could not hold.
const std::string& host_tag() {
  static const std::string tag = [] {
    char buf[256] = {};
    if (::gethostname(buf, sizeof buf - 1) != 0 || !buf[0]) std::strcpy(buf, "localhost");
    std::string t;
    for (const char* c = buf; *c && t.size() < 64; ++c)
      t += (std::isalnum(static_cast<unsigned char>(*c)) || *c == '.' || *c == '_') ? *c : '_';
    return t;
  }();
  return tag;
}

constexpr const char* kTmpMark = ".tmp-";
// The longest suffix temporary_name() adds: ".tmp-" + host (64) + "-" + pid + "-" + 6 hex + "-" + counter.
constexpr std::size_t kMaxSuffix = 5 + 64 + 1 + 10 + 1 + 6 + 1 + 10;

struct TempInfo {
  std::string host;
  long pid = 0;
};

// NAME.tmp-HOST-PID-STAMP-N -> {HOST, PID}; false for any other name.
bool parse_temporary(const std::string& name, TempInfo* t) {
  const std::size_t at = name.rfind(kTmpMark);
  if (at == std::string::npos || at == 0) return false;
  std::vector<std::string> f;
  std::stringstream ss(name.substr(at + std::strlen(kTmpMark)));
  for (std::string x; std::getline(ss, x, '-');) f.push_back(x);
  if (f.size() != 4 || f[0].empty() || f[1].empty() || f[1].find_first_not_of("0123456789") != std::string::npos) return false;
  t->host = f[0];
  t->pid = std::strtol(f[1].c_str(), nullptr, 10);
  return t->pid > 0;
}

bool is_stale(const TempInfo& t) {
  if (t.host != host_tag() || t.pid == long(::getpid())) return false;
  return ::kill(pid_t(t.pid), 0) != 0 && errno == ESRCH;
}

// The temporaries this process writes, for removal when it is interrupted. An entry with a
// `restore` path is an earlier output moved aside during a replacement: it goes back to its
// name if the new one is not there yet.
struct Active {
  std::mutex m;
  std::vector<std::pair<fs::path, fs::path>> paths;  // {temporary, restore-to or empty}
};
Active& active() {
  static Active a;
  return a;
}
void register_active(const fs::path& p, const fs::path& restore = {}) {
  std::lock_guard<std::mutex> l(active().m);
  active().paths.emplace_back(p, restore);
}
void unregister_active(const fs::path& p) {
  std::lock_guard<std::mutex> l(active().m);
  auto& v = active().paths;
  for (auto it = v.begin(); it != v.end(); ++it)
    if (it->first == p) {
      v.erase(it);
      return;
    }
}

// ------------------------------------------------------------------ inputs

struct Inputs {
  std::mutex m;
  std::set<std::string> files;
};
Inputs& inputs_registry() {
  static Inputs i;
  return i;
}

// ------------------------------------------------------------------ paths

fs::path normalized(const fs::path& p) {
  fs::path q = p;
  while (!q.empty() && !q.has_filename() && q.has_parent_path() && q != q.root_path()) q = q.parent_path();  // "out/" -> "out"
  return q;
}

// a lies strictly inside b (both canonical).
bool inside(const fs::path& a, const fs::path& b) {
  auto ai = a.begin(), bi = b.begin();
  for (; bi != b.end(); ++ai, ++bi)
    if (ai == a.end() || *ai != *bi) return false;
  return ai != a.end();
}

fs::path canonical_or_self(const fs::path& p) {
  std::error_code ec;
  fs::path c = fs::weakly_canonical(fs::absolute(p, ec), ec);
  return ec ? fs::absolute(p).lexically_normal() : c;
}

std::string qpath(const fs::path& p) { return "'" + p.string() + "'"; }

std::string read_head(const fs::path& p, std::size_t max_bytes) {
  std::ifstream in(p, std::ios::binary);
  std::string s(max_bytes, '\0');
  in.read(s.data(), std::streamsize(max_bytes));
  s.resize(std::size_t(in.gcount()));
  return s;
}

// A small JSON file (a manifest), or null when it is missing, large or not JSON.
json small_json(const fs::path& p) {
  std::error_code ec;
  if (!fs::is_regular_file(p, ec) || fs::file_size(p, ec) > (64u << 20) || ec) return nullptr;
  std::ifstream in(p, std::ios::binary);
  try {
    return json::parse(in);
  } catch (const std::exception&) {
    return nullptr;
  }
}

std::string json_manifest_problem(const fs::path& dir, const std::string& file, const std::string& key, const std::string& value) {
  const fs::path f = dir / file;
  std::error_code ec;
  if (!fs::exists(f, ec)) return "it has no " + file;
  const json j = small_json(f);
  if (!j.is_object()) return "its " + file + " is not a JSON object";
  if (!j.contains(key) || !j[key].is_string() || j[key].get<std::string>() != value)
    return "its " + file + " does not say " + key + ": " + value;
  return {};
}

// The first entry under dir (relative) that none of the patterns allows; "" if every one is.
std::string foreign_entry(const fs::path& dir, const std::vector<std::string>& patterns) {
  auto split = [](const std::string& s) {
    std::vector<std::string> v;
    std::size_t at = 0;
    for (std::size_t k; (k = s.find('/', at)) != std::string::npos; at = k + 1) v.push_back(s.substr(at, k - at));
    v.push_back(s.substr(at));
    return v;
  };
  // A directory is allowed when it matches the leading components of a pattern that goes deeper.
  auto dir_allowed = [&](const std::string& rel) {
    const std::vector<std::string> rc = split(rel);
    for (const std::string& p : patterns) {
      const std::vector<std::string> pc = split(p);
      if (rc.size() >= pc.size()) continue;
      std::size_t n = 0;
      while (n < rc.size() && ::fnmatch(pc[n].c_str(), rc[n].c_str(), 0) == 0) ++n;
      if (n == rc.size()) return true;
    }
    return false;
  };
  std::error_code ec;
  for (auto it = fs::recursive_directory_iterator(dir, fs::directory_options::none, ec); !ec && it != fs::recursive_directory_iterator();
       it.increment(ec)) {
    const std::string rel = fs::relative(it->path(), dir, ec).string();
    const fs::file_status st = it->symlink_status(ec);
    if (fs::is_directory(st)) {
      if (!dir_allowed(rel)) return rel + "/";
    } else if (fs::is_regular_file(st)) {
      bool ok = false;
      for (const std::string& p : patterns) ok = ok || ::fnmatch(p.c_str(), rel.c_str(), FNM_PATHNAME) == 0;
      if (!ok) return rel;
    } else {
      return rel + (fs::is_symlink(st) ? " (a symbolic link)" : " (not a regular file)");
    }
  }
  if (ec) return "(an entry that cannot be read: " + ec.message() + ")";
  return {};
}

bool empty_directory(const fs::path& p) {
  std::error_code ec;
  return fs::is_directory(p, ec) && fs::is_empty(p, ec) && !ec;
}

// "" when an existing `path` may be replaced (or resumed) as `kind`; otherwise the reason, as
// the end of a sentence that starts with the path.
std::string existing_problem(const fs::path& path, const OutputKind& kind) {
  std::error_code ec;
  const fs::file_status st = fs::symlink_status(path, ec);
  if (ec || !fs::exists(st)) return {};
  const std::string advice = "; remove or rename it, or give another path (nothing was written)";
  if (fs::is_symlink(st)) return "is a symbolic link: name the " + std::string(kind.directory ? "directory" : "file") + " itself" + advice;
  if (kind.directory) {
    if (!fs::is_directory(st)) return "exists and is not a directory" + advice;
    if (empty_directory(path)) return {};
    if (kind.policy == OutputKind::Policy::never)
      return "is not empty, and " + kind.name + " is written only into an absent or empty directory" + advice;
    if (const std::string why = kind.recognise ? kind.recognise(path) : "not recognised"; !why.empty())
      return "holds something other than " + kind.name + " (" + why + ")" + advice;
    if (kind.policy == OutputKind::Policy::replace)
      if (const std::string f = foreign_entry(path, kind.entries); !f.empty())
        return "holds '" + f + "', which `sltwin " + kind.command + "` does not write" + advice;
    return {};
  }
  if (fs::is_directory(st)) return "is a directory, not a file" + advice;
  if (!fs::is_regular_file(st)) return "exists and is not a regular file" + advice;
  if (kind.policy == OutputKind::Policy::never) return "exists" + advice;
  if (const std::string why = kind.recognise ? kind.recognise(path) : "not recognised"; !why.empty())
    return "is not a file that `sltwin " + kind.command + "` wrote (" + why + ")" + advice;
  return {};
}

void remove_quietly(const fs::path& p) {
  std::error_code ec;
  fs::remove_all(p, ec);
}

}  // namespace

// ------------------------------------------------------------------ kinds

std::string written_by(const std::string& command) { return "sltwin " + command; }

namespace output_kinds {

namespace {
std::vector<std::string> prefixed(const std::string& dir, const std::vector<std::string>& v) {
  std::vector<std::string> out;
  for (const std::string& e : v) out.push_back(dir + "/" + e);
  return out;
}
std::vector<std::string> operator+(std::vector<std::string> a, const std::vector<std::string>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

std::string stack_problem(const fs::path& dir) {
  std::error_code ec;
  if (!fs::exists(dir / "stack.json", ec)) return "it has no stack.json";
  const json j = small_json(dir / "stack.json");
  if (!j.is_object() || j.value("format", "") != "sltwin-stack") return "its stack.json is not an sltwin Stack";
  const std::string by = j.contains("written_by") && j["written_by"].is_string() ? j["written_by"].get<std::string>() : "";
  if (by == "capture") return "it was captured (stack.json: written_by capture), and a capture is never replaced";
  if (by == "render") return {};
  if (!by.empty()) return "stack.json says written_by " + by;
  // Written before written_by existed: a render has source sim and no capture time.
  const bool captured = j.contains("extra") && j["extra"].is_object() && j["extra"].contains("capture_ms");
  if (j.value("source", "") != "sim" || captured)
    return "its frames came from " + std::string(captured ? "a capture" : "source " + j.value("source", "?")) + ", which is never replaced";
  return {};
}

std::string recon_problem(const fs::path& dir) { return json_manifest_problem(dir, "recon.json", "format", "sltwin-recon"); }

const std::vector<std::string> kStackEntries = {"stack.json", "calib.yaml", "left/*.png", "right/*.png", "truth/*"};
const std::vector<std::string> kReconEntries = {"cloud.ply", "depth.exr", "disparity.exr", "disparity_raw.exr", "score.exr",
                                                "rectification.yaml", "recon.json", "timings.json"};
const std::vector<std::string> kCalibImagesEntries = {"left/*.png", "right/*.png", "poses.json", "truth_calib.yaml"};

std::string file_json_problem(const fs::path& f, const std::string& command) {
  const json j = small_json(f);
  if (!j.is_object()) return "not a JSON object";
  if (j.value("written_by", "") != written_by(command)) return "it does not say written_by: " + written_by(command);
  return {};
}

OutputKind dir_kind(const std::string& name, const std::string& command, OutputKind::Policy policy, const std::string& manifest,
                    std::function<std::string(const fs::path&)> recognise, std::vector<std::string> entries = {}) {
  OutputKind k;
  k.name = name;
  k.command = command;
  k.policy = policy;
  k.manifest = manifest;
  k.recognise = std::move(recognise);
  k.entries = std::move(entries);
  return k;
}

OutputKind file_kind(const std::string& name, const std::string& command, const std::string& manifest,
                     std::function<std::string(const fs::path&)> recognise) {
  OutputKind k = dir_kind(name, command, OutputKind::Policy::replace, manifest, std::move(recognise));
  k.directory = false;
  return k;
}
using P = OutputKind::Policy;
}  // namespace

OutputKind stack() { return dir_kind("a Stack written by `sltwin render`", "render", P::replace, "stack.json", stack_problem, kStackEntries); }

OutputKind capture() { return dir_kind("a captured Stack", "capture", P::never, "stack.json", nullptr); }

OutputKind recon() { return dir_kind("a reconstruction", "reconstruct", P::replace, "recon.json", recon_problem, kReconEntries); }

OutputKind demo() {
  const auto recognise = [](const fs::path& dir) -> std::string {
    if (read_head(dir / "report.md", 14) != "# sltwin demo\n") return "its report.md is not a demo report";
    if (const std::string p = recon_problem(dir); !p.empty()) return p;
    return stack_problem(dir / "stack");
  };
  return dir_kind("a demo output", "demo", P::replace, "report.md", recognise,
                  kReconEntries + std::vector<std::string>{"eval.json", "localize.json", "preview_*.png", "report.md"} +
                      prefixed("stack", kStackEntries) +
                      prefixed("recon_true_calibration", kReconEntries + std::vector<std::string>{"eval.json"}) +
                      std::vector<std::string>{"calibration/calib.yaml", "calibration/calib_report.json"} +
                      prefixed("calibration/calib_images", kCalibImagesEntries));
}

OutputKind calib_images() {
  const auto recognise = [](const fs::path& dir) -> std::string {
    const json j = small_json(dir / "poses.json");
    if (!j.is_object() || !j.contains("views") || !j.contains("rig")) return "no poses.json of rendered views";
    return {};
  };
  return dir_kind("rendered board views", "calibrate", P::replace, "poses.json", recognise, kCalibImagesEntries);
}

OutputKind fidelity() {
  const auto recognise = [](const fs::path& dir) -> std::string {
    const json j = small_json(dir / "fidelity.json");
    if (!j.is_object() || !j.contains("rows") || !j.contains("studies")) return "no fidelity.json";
    return {};
  };
  return dir_kind("a fidelity report", "fidelity", P::replace, "fidelity.json", recognise,
                  {"fidelity.json", "fidelity.csv", "report.md", "report.html", "ratios.png", "plots.json"});
}

OutputKind study(const std::string& name) {
  const auto recognise = [name](const fs::path& dir) -> std::string {
    if (const std::string p = json_manifest_problem(dir, "plan.json", "kind", "study"); !p.empty()) return p;
    const json j = small_json(dir / "plan.json");
    if (j.value("study", "") != name) return "its plan.json is of the " + j.value("study", "?") + " study";
    return {};
  };
  return dir_kind("the output of study " + name, "study", P::resume, "plan.json", recognise);
}

OutputKind dataset() {
  return dir_kind("a dataset", "dataset", P::resume, "plan.json",
                  [](const fs::path& dir) { return json_manifest_problem(dir, "plan.json", "kind", "dataset"); });
}

OutputKind live() { return dir_kind("live results", "live", P::never, "", nullptr); }

OutputKind calibration() {
  return file_kind("a calibration written by `sltwin calibrate`", "calibrate", kCalibrationMark, [](const fs::path& f) -> std::string {
    if (read_head(f, 256).find(std::string("# ") + kCalibrationMark) == std::string::npos)
      return std::string("no '# ") + kCalibrationMark + "' line at its top";
    return {};
  });
}

OutputKind calib_report() {
  return file_kind("a calibration report", "calibrate", "written_by", [](const fs::path& f) { return file_json_problem(f, "calibrate"); });
}

OutputKind pose() {
  return file_kind("a pose written by `sltwin localize`", "localize", "written_by", [](const fs::path& f) { return file_json_problem(f, "localize"); });
}

OutputKind track_csv() {
  return file_kind("a track written by `sltwin track`", "track", "its header", [](const fs::path& f) -> std::string {
    if (read_head(f, 64).rfind("frame,input,time_s,time_source,status,", 0) != 0) return "not a track.csv header";
    return {};
  });
}

OutputKind track_json() {
  return file_kind("a track summary", "track", "written_by", [](const fs::path& f) { return file_json_problem(f, "track"); });
}

}  // namespace output_kinds

// ------------------------------------------------------------------ the rule

void note_input(const fs::path& file) {
  Inputs& r = inputs_registry();
  std::lock_guard<std::mutex> l(r.m);
  r.files.insert(file.string());
}

std::vector<fs::path> inputs_read() {
  Inputs& r = inputs_registry();
  std::lock_guard<std::mutex> l(r.m);
  return {r.files.begin(), r.files.end()};
}

bool check_output(const fs::path& out_given, const OutputKind& kind, const std::vector<fs::path>& inputs, const std::string& option) {
  const std::string given = out_given.string();
  if (given.empty()) throw_input("<args>", option, "is empty: name the output " + std::string(kind.directory ? "directory" : "file"));
  for (char c : given)
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f)
      throw_input("<args>", option, "the path holds a control character (a newline or a tab?): give a plain path");
  const fs::path out = normalized(out_given);
  const std::string name = out.filename().string();
  if (name.empty() || name == "." || name == "..")
    throw_input(given, option, "names no new entry ('" + given + "'): give the path of the output itself, such as DIR/out");
  const fs::path abs = fs::absolute(out).lexically_normal();
  // The nearest existing parent must be a directory this process can write in.
  fs::path parent = abs.parent_path();
  std::error_code ec;
  while (!parent.empty() && !fs::exists(fs::symlink_status(parent, ec)) && parent != parent.root_path()) parent = parent.parent_path();
  if (!fs::is_directory(parent, ec))
    throw_input(given, option, qpath(parent) + " is a file, not a directory: the output cannot be made below it");
  const long name_max = ::pathconf(parent.c_str(), _PC_NAME_MAX);
  if (name.size() + kMaxSuffix > std::size_t(name_max > 0 ? name_max : 255))
    throw_input(given, option, "the name is " + std::to_string(name.size()) + " characters; with the temporary suffix it must fit in " +
                                   std::to_string(name_max > 0 ? name_max : 255) + ", so use at most " +
                                   std::to_string(std::size_t(name_max > 0 ? name_max : 255) - kMaxSuffix));
  if (abs.string().size() + kMaxSuffix >= PATH_MAX) throw_input(given, option, "the path is longer than the system allows");
  if (::access(parent.c_str(), W_OK | X_OK) != 0)
    throw_input(given, option, "cannot write in " + qpath(parent) + ": " + std::strerror(errno));
  // Inputs: the output may not be one, hold one, or lie in one.
  // Compared both as written and with symbolic links resolved: a link to an input, or an input
  // reached through a link, counts.
  const fs::path outs[2] = {abs, canonical_or_self(abs)};
  std::vector<fs::path> all = inputs;
  for (const fs::path& f : inputs_read()) all.push_back(f);
  for (const fs::path& in : all) {
    if (in.empty()) continue;
    const fs::path ins[2] = {fs::absolute(in).lexically_normal(), canonical_or_self(in)};
    for (const fs::path& o : outs)
      for (const fs::path& i : ins) {
        if (i == o) throw_input(given, option, "is the input " + qpath(in) + ": writing there would destroy it; give another path");
        if (inside(i, o))
          throw_input(given, option, "contains the input " + qpath(in) + ": replacing it would destroy that input; give another path");
        if (inside(o, i)) throw_input(given, option, "lies inside the input " + qpath(in) + ": give a path outside it");
      }
  }
  if (const std::string p = existing_problem(abs, kind); !p.empty()) throw_input(given, option, p);
  const bool earlier = fs::exists(fs::symlink_status(abs, ec)) && !empty_directory(abs);
  sweep_stale_temporaries(abs, earlier && kind.policy == OutputKind::Policy::resume);
  return earlier;
}

// ------------------------------------------------------------------ temporaries

std::string temporary_name(const fs::path& final_path) {
  static std::atomic<unsigned> counter{0};
  const auto t = std::chrono::steady_clock::now().time_since_epoch().count();
  std::ostringstream s;
  s << normalized(final_path).filename().string() << kTmpMark << host_tag() << "-" << ::getpid() << "-" << std::hex
    << (std::uint64_t(t) & 0xffffff) << "-" << std::dec << counter++;
  return (normalized(final_path).parent_path() / s.str()).string();
}

void sweep_stale_temporaries(const fs::path& final_path, bool within) {
  const fs::path f = normalized(fs::absolute(final_path));
  const std::string prefix = f.filename().string() + kTmpMark;
  std::error_code ec;
  std::vector<fs::path> stale;
  for (auto it = fs::directory_iterator(f.parent_path(), ec); !ec && it != fs::directory_iterator(); it.increment(ec)) {
    const std::string n = it->path().filename().string();
    TempInfo t;
    if (n.rfind(prefix, 0) == 0 && parse_temporary(n, &t) && is_stale(t)) stale.push_back(it->path());
  }
  if (within && fs::is_directory(f, ec))
    for (auto it = fs::recursive_directory_iterator(f, ec); !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) {
      TempInfo t;
      if (parse_temporary(it->path().filename().string(), &t) && is_stale(t)) {
        stale.push_back(it->path());
        it.disable_recursion_pending();
      }
    }
  for (const fs::path& p : stale) remove_quietly(p);
}

void remove_active_temporaries() noexcept {
  try {
    std::vector<std::pair<fs::path, fs::path>> v;
    {
      std::lock_guard<std::mutex> l(active().m);
      v = active().paths;
    }
    for (const auto& [p, restore] : v) {
      std::error_code ec;
      if (!restore.empty()) {  // an earlier output moved aside: back if the new one is not in place
        if (!fs::exists(fs::symlink_status(restore, ec))) fs::rename(p, restore, ec);
        else fs::remove_all(p, ec);
        continue;
      }
      // Renamed first, so that a thread still writing into it fails instead of recreating it.
      const fs::path gone = temporary_name(p);
      fs::rename(p, gone, ec);
      fs::remove_all(ec ? p : gone, ec);
    }
  } catch (...) {
  }
}

// ------------------------------------------------------------------ writers

void write_text_atomic(const fs::path& path_given, const std::string& text, const OutputKind* kind) {
  const fs::path path = normalized(path_given);
  const fs::path tmp = temporary_name(path);
  register_active(tmp);
  auto fail = [&](const std::string& why) {
    remove_quietly(tmp);
    unregister_active(tmp);
    throw std::runtime_error("cannot write " + path.string() + ": " + why);
  };
  {
    std::ofstream out(tmp, std::ios::binary);
    if (!out) fail(std::strerror(errno));
    out << text;
    out.flush();
    if (!out) fail(std::strerror(errno));
  }
  if (kind)
    if (const std::string p = existing_problem(path, *kind); !p.empty()) {
      remove_quietly(tmp);
      unregister_active(tmp);
      throw_input(path.string(), "--out", qpath(path) + " " + p);
    }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) fail(ec.message());
  unregister_active(tmp);
}

OutputDir::OutputDir(fs::path final_path, OutputKind kind) : final_(normalized(final_path)), kind_(std::move(kind)) {
  // The missing parents, outermost first, so that a failure removes exactly these.
  std::vector<fs::path> missing;
  std::error_code ec;
  for (fs::path p = fs::absolute(final_).parent_path(); !p.empty() && !fs::exists(fs::symlink_status(p, ec)); p = p.parent_path()) {
    missing.insert(missing.begin(), p);
    if (p == p.root_path()) break;
  }
  for (const fs::path& p : missing) {
    fs::create_directory(p);
    created_parents_.push_back(p);
  }
  sweep_stale_temporaries(final_);
  tmp_ = temporary_name(final_);
  register_active(tmp_);
  fs::create_directory(tmp_);
}

OutputDir::~OutputDir() {
  if (committed_) return;
  remove_quietly(tmp_);
  unregister_active(tmp_);
  std::error_code ec;
  for (auto it = created_parents_.rbegin(); it != created_parents_.rend(); ++it) fs::remove(*it, ec);  // only if still empty
}

void OutputDir::commit() {
  // What is at the final name now is checked again: it may have changed during the work.
  if (const std::string p = existing_problem(final_, kind_); !p.empty()) throw_input(final_.string(), "--out", qpath(final_) + " " + p);
  fs::path aside;
  std::error_code ec;
  if (fs::exists(fs::symlink_status(final_, ec))) {
    aside = temporary_name(final_);
    register_active(aside, final_);
    fs::rename(final_, aside);
  }
  fs::rename(tmp_, final_);
  committed_ = true;
  unregister_active(tmp_);
  if (!aside.empty()) {
    remove_quietly(aside);
    unregister_active(aside);
  }
}

}  // namespace sltwin
