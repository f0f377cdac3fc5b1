// `sltwin study NAME CONFIG --out DIR`: see study_core.h and docs/studies.md.
#pragma once
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "executor.h"

namespace sltwin::app {

using StudyMode = WorkMode;

struct StudyArgs {
  std::string name, config, out;
  bool quick = false;  // the CI size (each study <= 1 minute)
  bool full = false;   // the full size, where a study has one (trajectory: every capture)
  bool plots = true;   // false: data.csv and summary.json only (no matplotlib)
  int threads = 0;
  StudyMode mode = StudyMode::run;
  std::string dir;         // the plan directory of plan, run_point, merge, status and resubmit
  long point = -1;         // run_point's K
  bool allow_partial = false;
  ExecutorOptions exec;
};

std::vector<std::string> study_names();
// Runs the study; returns its summary.json. Bad input throws InputError (exit 2).
nlohmann::json run_study(const StudyArgs& a);

}  // namespace sltwin::app
