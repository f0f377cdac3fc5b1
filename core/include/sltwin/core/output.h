// The output rule (docs/reliability.md, "Outputs never destroy"), in one place for every
// command that writes:
// - work goes to a temporary name beside the output (NAME.tmp-HOST-PID-...) and is renamed
//   into place when complete;
// - an output replaces only an earlier output of the same kind, recognised by its manifest
//   (stack.json, recon.json, plan.json, ...) or, for a file, by its content, and only when every
//   entry in it is one that kind writes;
// - an output that is, contains or lies inside an input is refused;
// - everything is checked before any work, as an InputError naming the option (exit code 2);
// - temporaries are removed when a command fails or is interrupted (SIGINT, SIGTERM), and a
//   later run removes the stale ones of this host whose process no longer exists.
#pragma once
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

namespace sltwin {

namespace fs = std::filesystem;

// What a command writes, and how an earlier output of the same kind is recognised.
struct OutputKind {
  enum class Policy {
    replace,  // an earlier output of this kind is replaced (renders, reconstructions, reports)
    resume,   // an earlier output of this kind is continued in place (studies, datasets)
    never,    // only an absent path or an empty directory is written (captures, live results)
  };
  std::string name;        // for messages: "a Stack written by `sltwin render`"
  std::string command;     // the command that writes it: "render"
  bool directory = true;   // a directory or a single file
  Policy policy = Policy::replace;
  std::string manifest;    // the entry (or, for a file, the content) that marks it, for messages
  // "" when the existing `path` is an earlier output of this kind; otherwise why it is not.
  std::function<std::string(const fs::path& path)> recognise;
  // Directories: every entry (relative path; '*' matches within one name) this kind writes.
  // An earlier output holding anything else is not replaced.
  std::vector<std::string> entries;
};

// The kinds of output of the sltwin commands.
namespace output_kinds {
OutputKind stack();         // render: a Stack directory (truth/ included)
OutputKind capture();       // capture: a Stack from cameras, replay or the renderer; never replaced
OutputKind recon();         // reconstruct: cloud.ply, depth.exr, recon.json, ...
OutputKind demo();          // demo: a Stack, a calibration, a reconstruction and a report
OutputKind calib_images();  // calibrate --render: the rendered board views
OutputKind fidelity();      // fidelity: report.html, report.md, fidelity.csv, fidelity.json
OutputKind study(const std::string& name);  // study NAME: plan.json {kind: study, study: NAME}
OutputKind dataset();       // dataset: plan.json {kind: dataset}
OutputKind live();          // live --out: only an absent or empty directory
OutputKind calibration();   // calibrate --out: an OpenCV YAML calibration that calibrate wrote
OutputKind calib_report();  // calibrate: calib_report.json beside the calibration
OutputKind pose();          // localize --out: pose.json
OutputKind track_csv();     // track --out: track.csv
OutputKind track_json();    // track: track.json beside it
}  // namespace output_kinds

// The line or key by which the file kinds above are recognised; writers put it in.
inline constexpr const char* kCalibrationMark = "written by sltwin calibrate";
std::string written_by(const std::string& command);  // "sltwin COMMAND", the JSON "written_by"

// The whole rule, checked before any work; throws InputError naming `option`. `inputs` are the
// command's inputs (files and directories) besides every file read so far (inputs_read()).
// Returns true when an earlier output is there (to be replaced or resumed). Removes this
// host's stale temporaries beside `out` (and, for resumed outputs, inside it).
bool check_output(const fs::path& out, const OutputKind& kind, const std::vector<fs::path>& inputs = {},
                  const std::string& option = "--out");

// Every user file a reader opened (scene, camera, materials, meshes, calibrations, ...), so that
// the rule can refuse an output over any of them.
void note_input(const fs::path& file);
std::vector<fs::path> inputs_read();

// Temporaries: NAME.tmp-HOST-PID-STAMP-N, HOST without '-' (replaced by '_').
std::string temporary_name(const fs::path& final_path);
// Removes the temporaries of final_path (siblings named NAME.tmp-*) that belong to this host and
// to a process that no longer exists; others are left alone (another machine sharing the file
// system may own them). With `within`, also every such temporary anywhere inside final_path.
void sweep_stale_temporaries(const fs::path& final_path, bool within = false);
// The temporaries this process is writing right now, removed (for SIGINT and SIGTERM; the
// CLI calls it from its signal watcher, never from a signal handler).
void remove_active_temporaries() noexcept;

// Write text to path atomically (a temporary beside it, then rename). With a kind, an existing
// file at path is replaced only if that kind recognises it (checked again at the rename).
void write_text_atomic(const fs::path& path, const std::string& text, const OutputKind* kind = nullptr);

// A directory written under a temporary name and renamed into place by commit(), which
// replaces an existing directory only if `kind` recognises it. If commit() is never called
// (an exception), the temporary and any parent directories it created are removed, so no
// partial output is left behind.
class OutputDir {
 public:
  OutputDir(fs::path final_path, OutputKind kind);
  ~OutputDir();
  OutputDir(const OutputDir&) = delete;
  OutputDir& operator=(const OutputDir&) = delete;
  const fs::path& tmp() const { return tmp_; }
  const fs::path& final_path() const { return final_; }
  fs::path operator/(const std::string& rel) const { return tmp_ / rel; }
  void commit();

 private:
  fs::path final_, tmp_;
  OutputKind kind_;
  std::vector<fs::path> created_parents_;  // made for this output, removed again on failure
  bool committed_ = false;
};

}  // namespace sltwin
