// Progress reporting for long work: a redrawn bar on a terminal, plain lines otherwise.
#pragma once
#include <atomic>
#include <chrono>
#include <mutex>
#include <string>

namespace sltwin {

class Progress {
 public:
  Progress(std::string label, long total, bool enabled = true);
  ~Progress();
  void add(long n = 1);  // thread-safe
  void finish();

 private:
  void draw(long done, bool final);
  std::string label_;
  long total_;
  bool enabled_, tty_, finished_ = false;
  std::atomic<long> done_{0};
  int last_percent_ = -1;
  std::mutex mutex_;
  std::chrono::steady_clock::time_point start_;
};

// Globally silences progress output (tests, --quiet).
void set_progress_enabled(bool on);

}  // namespace sltwin
