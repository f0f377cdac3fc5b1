// Executors for planned work (studies and datasets split into plan, points and merge): a local
// process pool, and Slurm job arrays. A plan directory holds plan.json ({"points": [{"index",
// "id", "hash"}], ...}) and one result file per finished or failed point; the status of the
// work comes from those files alone (not from the scheduler's accounting).
#pragma once
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace sltwin::app {

// plan: write DIR/plan.json and stop; run_point: compute point K of a plan; merge: the outputs
// from a plan's finished points; status: counts from the point files; resubmit: the failed and
// missing points again (slurm or local); run: all of it, here or on Slurm (plan, then an array
// job and a merge job).
enum class WorkMode { run, plan, run_point, merge, status, resubmit };

struct SlurmOptions {
  std::string partition, time, mem;  // sbatch --partition, --time, --mem ("" = the cluster's default)
  int cpus_per_task = 1;
  int max_parallel = 0;  // the %P of --array (0: no limit)
  void check() const;    // throws InputError naming the option
};

struct ExecutorOptions {
  std::string kind = "local";  // local | slurm
  int jobs = 1;                // local: worker processes (1: in this process)
  SlurmOptions slurm;
  void check() const;
};

struct PlanStatus {
  std::vector<long> done, failed, pending;  // point indices
  std::vector<std::string> failed_errors;   // one per failed point
  nlohmann::json to_json(const nlohmann::json& plan) const;
  std::vector<long> not_done() const;  // failed and pending, sorted
};

// Threads for each of `jobs` worker processes sharing `threads` (0: all hardware threads).
int threads_per_worker(int threads, int jobs);
// The array job ids of a submit_slurm() record, comma-separated.
std::string array_job_ids(const nlohmann::json& submission);

// Reads DIR/plan.json (InputError naming it when missing or malformed).
nlohmann::json read_plan(const std::filesystem::path& dir);
// The status of every point of a plan from its result files, DIR/<results>/<id>.json: "done"
// with the plan's hash, "failed" with it, or pending (absent, stale or unreadable).
// A point's or sample's result file as JSON, or null when it is absent or not whole JSON (a
// run still writing it, or killed); read through the bounded reader (core/input_file.h).
nlohmann::json read_result_file(const std::filesystem::path& file);

PlanStatus plan_status(const std::filesystem::path& dir, const nlohmann::json& plan, const std::string& results);
// Writes a point's result file for a failure (atomically).
void write_failed(const std::filesystem::path& file, const std::string& id, const std::string& hash, const std::string& error);
// Fault injection for executor tests: true when `id` is listed in $SLTWIN_FAIL_POINTS (commas).
bool failing_on_purpose(const std::string& id);

// This executable's path (/proc/self/exe).
std::string self_exe();

// Runs `sltwin -q COMMAND... --run-point DIR K --threads T` for each index K, `jobs` at a time;
// returns the indices whose process failed.
std::vector<long> run_local_pool(const std::vector<std::string>& command, const std::filesystem::path& dir,
                                 const std::vector<long>& indices, int jobs, int threads);

// Submits `sbatch --array=0-(n-1)%P` jobs (at most 1000 tasks each, so the task ids stay below
// Slurm's default MaxArraySize) whose task i runs `COMMAND... --run-point DIR K` for the i-th
// index K of its task list, and a merge job `COMMAND... --merge DIR` with --dependency=afterok
// on all of them; once it is queued, the earlier merge jobs of DIR are cancelled. Scripts, task
// lists and logs go to DIR/slurm/; the ids are appended to DIR/slurm/jobs.json and returned
// ({"array_jobs", "merge_job", "tasks", "points"}).
nlohmann::json submit_slurm(const std::vector<std::string>& command, const std::filesystem::path& dir,
                            const std::vector<long>& indices, const SlurmOptions& o);

}  // namespace sltwin::app
