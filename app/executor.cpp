#include "executor.h"

#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <sstream>
#include <thread>

#include "sltwin/core/error.h"
#include "sltwin/core/input_file.h"
#include "sltwin/core/io.h"
#include "signals.h"

extern char** environ;

namespace sltwin::app {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {
std::string sh_quote(const std::string& v) {
  std::string q = "'";
  for (char c : v) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

// Runs a shell command: its stdout, its stderr and its exit status.
struct Captured {
  std::string out, err;
  int rc = -1;
};
Captured capture(const std::string& cmd) {
  char errf[] = "/tmp/sltwin-cmd-XXXXXX";
  const int fd = mkstemp(errf);
  if (fd < 0) throw std::runtime_error("cannot make a temporary file for: " + cmd);
  close(fd);
  Captured c;
  FILE* p = popen((cmd + " 2>" + sh_quote(errf)).c_str(), "r");
  if (!p) {
    std::remove(errf);
    throw std::runtime_error("cannot run: " + cmd);
  }
  std::array<char, 4096> buf;
  for (std::size_t n; (n = fread(buf.data(), 1, buf.size(), p)) > 0;) c.out.append(buf.data(), n);
  const int st = pclose(p);
  c.rc = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  std::ifstream in(errf);
  c.err.assign(std::istreambuf_iterator<char>(in), {});
  std::remove(errf);
  return c;
}

std::string index_list(const std::vector<long>& indices) {
  // Runs of consecutive indices as a-b, the rest comma-separated: 0-31 or 3,7,9-11.
  std::string s;
  for (std::size_t i = 0; i < indices.size();) {
    std::size_t j = i;
    while (j + 1 < indices.size() && indices[j + 1] == indices[j] + 1) ++j;
    if (!s.empty()) s += ',';
    s += std::to_string(indices[i]);
    if (j > i) {
      s += '-';
      s += std::to_string(indices[j]);
    }
    i = j + 1;
  }
  return s;
}
}  // namespace

void SlurmOptions::check() const {
  if (cpus_per_task < 1 || cpus_per_task > 1024) throw_input("<args>", "--cpus-per-task", "must be in [1, 1024]");
  if (max_parallel < 0) throw_input("<args>", "--max-parallel", "must be >= 0 (0: no limit)");
  auto plain = [](const std::string& s, const char* opt) {
    for (char c : s)
      if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == ':' || c == '_' || c == '.'))
        throw_input("<args>", opt, "'" + s + "' has characters sbatch does not take here");
  };
  plain(partition, "--partition");
  plain(time, "--time");
  plain(mem, "--mem");
}

void ExecutorOptions::check() const {
  if (kind != "local" && kind != "slurm") throw_input("<args>", "--executor", "'" + kind + "' is not local or slurm");
  if (jobs < 1 || jobs > 256) throw_input("<args>", "--jobs", "must be in [1, 256]");
  if (kind == "slurm") slurm.check();
}

json read_plan(const fs::path& dir) {
  const fs::path f = dir / "plan.json";
  if (!path_exists(f)) throw_input(f.string(), "", "no plan here (make one with --plan DIR)");
  const json p = read_json(f);  // malformed JSON: InputError naming the file
  if (!p.is_object() || !p.contains("points") || !p["points"].is_array()) throw_input(f.string(), "points", "not a plan");
  for (std::size_t i = 0; i < p["points"].size(); ++i) {
    const json& q = p["points"][i];
    if (!q.is_object() || !q.contains("id") || !q["id"].is_string() || !q.contains("hash") || !q["hash"].is_string() ||
        q.value("index", -1L) != long(i))
      throw_input(f.string(), "points[" + std::to_string(i) + "]", "expected {index: " + std::to_string(i) + ", id, hash}");
  }
  return p;
}

json read_result_file(const fs::path& file) {
  if (!path_exists(file)) return nullptr;
  try {
    return json::parse(read_input_file(file, FileKind::json));
  } catch (const std::exception&) {  // InputError (not a regular file, too large) or a parse error
    return nullptr;
  }
}

PlanStatus plan_status(const fs::path& dir, const json& plan, const std::string& results) {
  PlanStatus s;
  for (const json& q : plan["points"]) {
    const long k = q["index"].get<long>();
    const fs::path f = dir / results / (q["id"].get<std::string>() + ".json");
    const json j = read_result_file(f);
    if (j.is_null()) {
      s.pending.push_back(k);
      continue;
    }
    try {  // a result that is not an object is pending
      if (j.value("hash", "") != q["hash"].get<std::string>()) {
        s.pending.push_back(k);
      } else if (j.value("status", "") == "done") {
        s.done.push_back(k);
      } else if (j.value("status", "") == "failed") {
        s.failed.push_back(k);
        s.failed_errors.push_back(j.value("error", "(no message)"));
      } else {
        s.pending.push_back(k);
      }
    } catch (const std::exception&) {
      s.pending.push_back(k);
    }
  }
  return s;
}

json PlanStatus::to_json(const json& plan) const {
  json failed_list = json::array();
  for (std::size_t i = 0; i < failed.size(); ++i)
    failed_list.push_back({{"index", failed[i]}, {"id", plan["points"][std::size_t(failed[i])]["id"]}, {"error", failed_errors[i]}});
  json pending_ids = json::array();
  for (long k : pending) pending_ids.push_back(plan["points"][std::size_t(k)]["id"]);
  return {{"points", plan["points"].size()}, {"done", done.size()}, {"failed", failed.size()}, {"pending", pending.size()},
          {"failed_points", failed_list}, {"pending_points", pending_ids}};
}

std::vector<long> PlanStatus::not_done() const {
  std::vector<long> v = failed;
  v.insert(v.end(), pending.begin(), pending.end());
  std::sort(v.begin(), v.end());
  return v;
}

int threads_per_worker(int threads, int jobs) {
  return std::max(1, (threads > 0 ? threads : int(std::thread::hardware_concurrency())) / std::max(1, jobs));
}

std::string array_job_ids(const json& submission) {
  std::string ids;
  for (const json& id : submission["array_jobs"]) {
    if (!ids.empty()) ids += ", ";
    ids += id.get<std::string>();
  }
  return ids;
}

void write_failed(const fs::path& file, const std::string& id, const std::string& hash, const std::string& error) {
  write_json(file, {{"id", id}, {"hash", hash}, {"status", "failed"}, {"error", error}});
}

bool failing_on_purpose(const std::string& id) {
  const char* v = std::getenv("SLTWIN_FAIL_POINTS");
  if (!v) return false;
  std::stringstream ss(v);
  for (std::string t; std::getline(ss, t, ',');)
    if (t == id) return true;
  return false;
}

std::string self_exe() {
  std::error_code ec;
  const fs::path p = fs::read_symlink("/proc/self/exe", ec);
  if (ec) throw std::runtime_error("cannot find this executable (/proc/self/exe): " + ec.message());
  return p.string();
}

std::vector<long> run_local_pool(const std::vector<std::string>& command, const fs::path& dir, const std::vector<long>& indices, int jobs,
                                 int threads) {
  const std::string exe = self_exe();
  // Each worker dies with this process (app/signals.h): it is told our pid.
  std::vector<std::string> env_strings;
  for (char** e = environ; *e; ++e)
    if (std::string(*e).rfind(std::string(kParentPidVar) + "=", 0) != 0) env_strings.emplace_back(*e);
  env_strings.push_back(std::string(kParentPidVar) + "=" + std::to_string(::getpid()));
  std::vector<char*> envp;
  for (std::string& e : env_strings) envp.push_back(e.data());
  envp.push_back(nullptr);
  std::map<pid_t, long> running;
  std::vector<long> failed;
  std::size_t next = 0;
  auto reap = [&] {
    int st = 0;
    const pid_t pid = waitpid(-1, &st, 0);
    hold_if_stopping();  // a worker stopped by a signal to this process is not a failed point
    if (pid <= 0) return;
    const auto it = running.find(pid);
    if (it == running.end()) return;
    if (!WIFEXITED(st) || WEXITSTATUS(st) != 0) failed.push_back(it->second);
    remove_worker(pid);
    running.erase(it);
  };
  while (next < indices.size() || !running.empty()) {
    while (next < indices.size() && int(running.size()) < jobs) {
      std::vector<std::string> args = {exe, "-q"};
      args.insert(args.end(), command.begin(), command.end());
      for (const std::string& a : {std::string("--run-point"), dir.string(), std::to_string(indices[next]), std::string("--threads"),
                                   std::to_string(threads)})
        args.push_back(a);
      std::vector<char*> argv;
      for (std::string& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      pid_t pid = 0;
      if ((pid = spawn_worker(exe.c_str(), argv.data(), envp.data())) < 0) {
        while (!running.empty()) reap();  // the workers already started finish first
        throw std::runtime_error("cannot start a worker process (" + exe + ")");
      }
      running[pid] = indices[next++];
    }
    if (!running.empty()) reap();
  }
  std::sort(failed.begin(), failed.end());
  return failed;
}

json submit_slurm(const std::vector<std::string>& command, const fs::path& dir, const std::vector<long>& indices, const SlurmOptions& o) {
  if (indices.empty()) throw std::invalid_argument("submit_slurm: no points");
  const fs::path sdir = dir / "slurm";
  fs::create_directories(sdir);
  const std::string exe = self_exe();
  std::string cmd = sh_quote(exe) + " -q";
  for (const std::string& c : command) {
    cmd += ' ';
    cmd += sh_quote(c);
  }
  const std::string absdir = fs::absolute(dir).lexically_normal().string();
  // A task's point is line SLURM_ARRAY_TASK_ID + 1 of the task list given as $1, so the
  // array ids stay below Slurm's MaxArraySize (1001 by default) whatever the plan's size.
  write_text_atomic(sdir / "array.sh", "#!/bin/sh\n# One point per array task (written by sltwin); $1: the task list.\n"
                                       "K=$(sed -n \"$((SLURM_ARRAY_TASK_ID + 1))p\" \"$1\")\n"
                                       "[ -n \"$K\" ] || { echo \"no point for task $SLURM_ARRAY_TASK_ID in $1\" >&2; exit 1; }\n"
                                       "exec " + cmd + " --run-point " + sh_quote(absdir) + " \"$K\" --threads " +
                                       std::to_string(o.cpus_per_task) + "\n");
  write_text_atomic(sdir / "merge.sh", "#!/bin/sh\n# The merge, once every array task succeeded (written by sltwin).\nexec " + cmd + " --merge " +
                                          sh_quote(absdir) + "\n");
  std::string common;
  if (!o.partition.empty()) common += " --partition=" + o.partition;
  if (!o.time.empty()) common += " --time=" + o.time;
  if (!o.mem.empty()) common += " --mem=" + o.mem;
  std::string name = "sltwin-" + command[0];
  if (command.size() > 1 && command[0] == "study") {
    name += '-';
    name += command[1];
  }
  auto sbatch = [&](const std::string& args) {
    const Captured c = capture("sbatch --parsable" + args);
    if (c.rc != 0) throw std::runtime_error("sbatch failed (exit " + std::to_string(c.rc) + "): " + c.err + c.out);
    // The id is stdout's last line ("123" or "123;cluster"); warnings go to stderr.
    std::string last;
    std::istringstream lines(c.out);
    for (std::string l; std::getline(lines, l);)
      if (!l.empty()) last = l;
    const std::string id = last.substr(0, last.find(';'));
    if (id.empty() || id.find_first_not_of("0123456789") != std::string::npos) throw std::runtime_error("sbatch gave no job id: " + c.out + c.err);
    return id;
  };
  json jobs = json::array();
  if (path_exists(sdir / "jobs.json")) {
    try {
      jobs = read_json(sdir / "jobs.json");
    } catch (const std::exception&) {
      jobs = json::array();
    }
  }
  // Arrays of at most 1000 tasks, each with its task list.
  constexpr std::size_t kChunk = 1000;
  json array_ids = json::array();
  std::string dependency = "afterok";
  for (std::size_t at = 0, part = 0; at < indices.size(); at += kChunk, ++part) {
    const std::size_t n = std::min(kChunk, indices.size() - at);
    std::string list;
    for (std::size_t i = 0; i < n; ++i) list += std::to_string(indices[at + i]) + "\n";
    const fs::path tasks = sdir / ("tasks_" + std::to_string(jobs.size()) + "_" + std::to_string(part) + ".txt");
    write_text_atomic(tasks, list);
    std::string range = "0-" + std::to_string(n - 1);
    if (o.max_parallel > 0) {
      range += '%';
      range += std::to_string(o.max_parallel);
    }
    const std::string id = sbatch(common + " --job-name=" + name + " --array=" + range + " --cpus-per-task=" + std::to_string(o.cpus_per_task) +
                                  " --output=" + sh_quote((sdir / "%A_%a.out").string()) + " " + sh_quote((sdir / "array.sh").string()) + " " +
                                  sh_quote(tasks.string()));
    array_ids.push_back(id);
    dependency += ":" + id;
  }
  const std::string merge_id = sbatch(common + " --job-name=" + name + "-merge --dependency=" + dependency +
                                      " --output=" + sh_quote((sdir / "merge_%j.out").string()) + " " + sh_quote((sdir / "merge.sh").string()));
  // Only now, with the new merge queued: an earlier merge job waits on tasks that failed and
  // would never run.
  for (const json& j : jobs)
    if (j.contains("merge_job")) capture("scancel " + sh_quote(j["merge_job"].get<std::string>()));
  const json rec = {{"array_jobs", array_ids}, {"merge_job", merge_id}, {"tasks", indices.size()}, {"points", index_list(indices)}};
  jobs.push_back(rec);
  write_json(sdir / "jobs.json", jobs);
  return rec;
}

}  // namespace sltwin::app
