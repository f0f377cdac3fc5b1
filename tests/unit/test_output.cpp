// The output rule (core/output.h): what an output may replace, the inputs it may not touch,
// the checks made before any work, and the temporaries.
#include <catch2/catch.hpp>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

#include "sltwin/core/error.h"
#include "sltwin/core/output.h"

namespace fs = std::filesystem;
using namespace sltwin;

namespace {
fs::path fresh(const std::string& name) {
  const fs::path d = fs::path(SLTWIN_TEST_TMP) / "output" / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}
void put(const fs::path& p, const std::string& text) {
  fs::create_directories(p.parent_path());
  std::ofstream(p, std::ios::binary) << text;
}
std::string get(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), {}};
}
int entries(const fs::path& d) {
  int n = 0;
  for (const auto& e : fs::directory_iterator(d)) (void)e, ++n;
  return n;
}
// A recon directory as `sltwin reconstruct` writes it.
void fake_recon(const fs::path& d) {
  put(d / "recon.json", "{\"format\": \"sltwin-recon\", \"format_version\": 1}");
  put(d / "cloud.ply", "ply");
  put(d / "depth.exr", "exr");
}
// A pid that surely belongs to no process: a child that has exited and been reaped.
long dead_pid() {
  const pid_t p = ::fork();
  if (p == 0) ::_exit(0);
  int st = 0;
  ::waitpid(p, &st, 0);
  return long(p);
}
std::string host() {
  // The temporary's host field, as the library writes it (from a name it makes).
  const std::string n = fs::path(temporary_name("/x/y")).filename().string();
  const std::string rest = n.substr(n.find(".tmp-") + 5);
  return rest.substr(0, rest.find('-'));
}
}  // namespace

TEST_CASE("OutputDir leaves nothing behind unless committed, parents included") {
  const fs::path base = fresh("outdir");
  {
    OutputDir o(base / "new" / "deeper" / "a", output_kinds::recon());
    write_text_atomic(o / "recon.json", "{}");
    CHECK(fs::exists(o.tmp()));
  }
  CHECK(fs::is_empty(base));  // the temporary and both parents it made are gone
  {
    OutputDir o(base / "a", output_kinds::recon());
    fake_recon(o.tmp());
    o.commit();
  }
  CHECK(fs::exists(base / "a" / "recon.json"));
  {
    OutputDir o(base / "a", output_kinds::recon());  // replaces an earlier reconstruction
    put(o / "recon.json", "{\"format\": \"sltwin-recon\", \"new\": 1}");
    o.commit();
  }
  CHECK(get(base / "a" / "recon.json").find("new") != std::string::npos);
  CHECK(!fs::exists(base / "a" / "cloud.ply"));
  CHECK(entries(base) == 1);
}

TEST_CASE("an output replaces only an earlier output of its kind, checked again at the rename") {
  const fs::path base = fresh("replace");
  fake_recon(base / "r");
  put(base / "r" / "notes.txt", "precious");
  CHECK_THROWS_WITH(check_output(base / "r", output_kinds::recon()), Catch::Contains("notes.txt") && Catch::Contains("remove or rename"));
  // A user file that appears during the work stops the commit; both stay as they were.
  fake_recon(base / "s");
  CHECK(check_output(base / "s", output_kinds::recon()));
  {
    OutputDir o(base / "s", output_kinds::recon());
    fake_recon(o.tmp());
    put(base / "s" / "thesis" / "ch1.tex", "precious");
    CHECK_THROWS_AS(o.commit(), InputError);
  }
  CHECK(get(base / "s" / "thesis" / "ch1.tex") == "precious");
  CHECK(entries(base) == 2);
  // Another kind's output is not this kind's.
  put(base / "stack" / "stack.json", "{\"format\": \"sltwin-stack\", \"source\": \"sim\", \"written_by\": \"render\"}");
  CHECK_THROWS_WITH(check_output(base / "stack", output_kinds::recon()), Catch::Contains("recon.json"));
  CHECK_NOTHROW(check_output(base / "stack", output_kinds::stack()));
  // A capture is never replaced, by render or by capture.
  put(base / "cap" / "stack.json", "{\"format\": \"sltwin-stack\", \"source\": \"sim\", \"written_by\": \"capture\"}");
  CHECK_THROWS_WITH(check_output(base / "cap", output_kinds::stack()), Catch::Contains("never replaced"));
  CHECK_THROWS_WITH(check_output(base / "cap", output_kinds::capture()), Catch::Contains("absent or empty"));
  put(base / "old_live" / "stack.json", "{\"format\": \"sltwin-stack\", \"source\": \"live\"}");
  CHECK_THROWS_WITH(check_output(base / "old_live", output_kinds::stack()), Catch::Contains("never replaced"));
  // An empty directory counts as absent; a file where a directory goes does not.
  fs::create_directories(base / "empty");
  CHECK_FALSE(check_output(base / "empty", output_kinds::capture()));
  put(base / "plain.txt", "x");
  CHECK_THROWS_WITH(check_output(base / "plain.txt", output_kinds::recon()), Catch::Contains("not a directory"));
}

TEST_CASE("the path is checked before any work") {
  const fs::path base = fresh("paths");
  CHECK_THROWS_WITH(check_output("", output_kinds::recon()), Catch::Contains("empty"));
  CHECK_THROWS_WITH(check_output(base / "a\nb", output_kinds::recon()), Catch::Contains("control character"));
  CHECK_THROWS_WITH(check_output(base / ".", output_kinds::recon()), Catch::Contains("no new entry"));
  CHECK_THROWS_WITH(check_output(base / "..", output_kinds::recon()), Catch::Contains("no new entry"));
  put(base / "file", "x");
  CHECK_THROWS_WITH(check_output(base / "file" / "out", output_kinds::recon()), Catch::Contains("is a file, not a directory"));
  CHECK_THROWS_WITH(check_output(base / std::string(250, 'n'), output_kinds::recon()), Catch::Contains("characters"));
  CHECK_FALSE(check_output(base / "new" / "deeper" / "out", output_kinds::recon()));  // parents may be missing
  CHECK(!fs::exists(base / "new"));  // and the check made nothing
  fs::create_symlink(base / "file", base / "link");
  CHECK_THROWS_WITH(check_output(base / "link", output_kinds::pose()), Catch::Contains("symbolic link"));
}

TEST_CASE("an output is not, does not hold and does not lie inside an input") {
  const fs::path base = fresh("inputs");
  put(base / "stack" / "stack.json", "{\"format\": \"sltwin-stack\", \"source\": \"sim\", \"written_by\": \"render\"}");
  put(base / "scenes" / "scene.yaml", "seed: 1\n");
  CHECK_THROWS_WITH(check_output(base / "stack", output_kinds::stack(), {base / "stack"}), Catch::Contains("is the input"));
  CHECK_THROWS_WITH(check_output(base, output_kinds::recon(), {base / "stack"}), Catch::Contains("contains the input"));
  CHECK_THROWS_WITH(check_output(base / "stack" / "recon", output_kinds::recon(), {base / "stack"}), Catch::Contains("lies inside"));
  CHECK_THROWS_WITH(check_output(base / "scenes", output_kinds::stack(), {base / "scenes" / "scene.yaml"}), Catch::Contains("contains the input"));
  // Through a symbolic link, and through the files a reader noted.
  fs::create_symlink(base / "stack", base / "alias");
  CHECK_THROWS_WITH(check_output(base / "alias" / "recon", output_kinds::recon(), {base / "stack"}), Catch::Contains("lies inside"));
  put(base / "cam" / "camera.yaml", "x");
  note_input(base / "cam" / "camera.yaml");
  CHECK_THROWS_WITH(check_output(base / "cam", output_kinds::stack()), Catch::Contains("camera.yaml"));
  CHECK_NOTHROW(check_output(base / "recon", output_kinds::recon(), {base / "stack"}));
}

TEST_CASE("a file output replaces only a file that its command wrote") {
  const fs::path base = fresh("files");
  const OutputKind pose = output_kinds::pose();
  put(base / "mine.json", "{\"written_by\": \"sltwin localize\", \"converged\": true}");
  put(base / "theirs.json", "{\"converged\": true}");
  CHECK(check_output(base / "mine.json", pose));
  CHECK_THROWS_WITH(check_output(base / "theirs.json", pose), Catch::Contains("written_by"));
  write_text_atomic(base / "mine.json", "{\"written_by\": \"sltwin localize\", \"new\": 1}", &pose);
  CHECK(get(base / "mine.json").find("new") != std::string::npos);
  CHECK_THROWS_AS(write_text_atomic(base / "theirs.json", "{}", &pose), InputError);
  CHECK(get(base / "theirs.json") == "{\"converged\": true}");
  fs::create_directories(base / "dir.json");
  CHECK_THROWS_WITH(check_output(base / "dir.json", pose), Catch::Contains("is a directory"));
  // A calibration is known by the line calibrate puts at its top.
  put(base / "cal.yaml", std::string("%YAML:1.0\n---\n# ") + kCalibrationMark + "\nimage_size: [ 1, 1 ]\n");
  put(base / "other.yaml", "%YAML:1.0\n---\nimage_size: [ 1, 1 ]\n");
  CHECK(check_output(base / "cal.yaml", output_kinds::calibration()));
  CHECK_THROWS_AS(check_output(base / "other.yaml", output_kinds::calibration()), InputError);
  // A failed write removes its temporary: the rename onto a non-empty directory fails.
  put(base / "busy" / "x", "x");
  CHECK_THROWS(write_text_atomic(base / "busy", "text"));
  CHECK(entries(base) == 6);
}

TEST_CASE("temporaries: this host's stale ones are swept, a live process's and another host's stay") {
  const fs::path base = fresh("sweep");
  const std::string h = host();
  const long dead = dead_pid();
  const fs::path stale = base / ("out.tmp-" + h + "-" + std::to_string(dead) + "-abc-0");
  const fs::path alive = base / ("out.tmp-" + h + "-" + std::to_string(::getppid()) + "-abc-0");
  const fs::path foreign = base / ("out.tmp-" + h + "x-" + std::to_string(dead) + "-abc-0");
  const fs::path other = base / ("other.tmp-" + h + "-" + std::to_string(dead) + "-abc-0");
  for (const fs::path& p : {stale, alive, foreign, other}) put(p / "f", "x");
  put(base / "out" / "samples" / ("000001.tmp-" + h + "-" + std::to_string(dead) + "-abc-1") / "stack.json", "{}");
  put(base / "out" / "points" / ("p.json.tmp-" + h + "-" + std::to_string(dead) + "-abc-2"), "{");
  put(base / "out" / "points" / "p.json", "{}");
  sweep_stale_temporaries(base / "out");
  CHECK(!fs::exists(stale));
  CHECK(fs::exists(alive));
  CHECK(fs::exists(foreign));
  CHECK(fs::exists(other));  // another output's
  CHECK(fs::exists(base / "out" / "samples"));
  CHECK(entries(base / "out" / "samples") == 1);  // inside only with `within`
  sweep_stale_temporaries(base / "out", true);
  CHECK(entries(base / "out" / "samples") == 0);
  CHECK(entries(base / "out" / "points") == 1);
  CHECK(fs::exists(base / "out" / "points" / "p.json"));
}

TEST_CASE("an interrupted process's temporaries are removed, an earlier output is kept") {
  const fs::path base = fresh("interrupt");
  fake_recon(base / "r");
  OutputDir o(base / "r", output_kinds::recon());
  fake_recon(o.tmp());
  const fs::path tmp = o.tmp();
  remove_active_temporaries();
  CHECK(!fs::exists(tmp));
  CHECK(fs::exists(base / "r" / "recon.json"));
  CHECK(entries(base) == 1);
}
