// `sltwin dataset CONFIG --out DIR --count N`: randomized scenes (objects from a glTF set and
// built-in shapes, materials, poses, background, sun, motion) rendered into Stack directories
// with their truth, and a manifest.jsonl with one line per sample. Sample k depends only on the
// config, the dataset seed and k: deterministic per seed whatever the thread count, and
// resumable (a finished sample is kept on rerun). docs/dataset.md has the format.
#pragma once
#include <nlohmann/json.hpp>
#include <string>

#include "executor.h"

namespace sltwin::app {

struct DatasetArgs {
  std::string config, out;
  long count = 0;
  bool quick = false;  // the config's quick: section on top (CI size)
  int threads = 0;
  WorkMode mode = WorkMode::run;
  std::string dir;  // the plan directory of plan, run_point, merge, status and resubmit
  long point = -1;  // run_point's K
  ExecutorOptions exec;
};

// Returns the summary ({"count", "rendered", "reused", "seconds"}). Bad input throws InputError
// before anything is written.
nlohmann::json run_dataset(const DatasetArgs& a);

}  // namespace sltwin::app
