#include "sltwin/core/progress.h"

#include <cstdio>
#include <unistd.h>

namespace sltwin {
namespace {
std::atomic<bool> g_enabled{true};
}

void set_progress_enabled(bool on) { g_enabled = on; }

Progress::Progress(std::string label, long total, bool enabled)
    : label_(std::move(label)),
      total_(total > 0 ? total : 1),
      enabled_(enabled && g_enabled),
      tty_(::isatty(STDERR_FILENO)),
      start_(std::chrono::steady_clock::now()) {}

Progress::~Progress() { finish(); }

void Progress::add(long n) {
  const long d = done_ += n;
  if (!enabled_) return;
  std::lock_guard<std::mutex> lock(mutex_);
  draw(d, false);
}

void Progress::finish() {
  if (finished_) return;
  finished_ = true;
  if (!enabled_) return;
  std::lock_guard<std::mutex> lock(mutex_);
  draw(total_, true);
}

void Progress::draw(long done, bool final) {
  const int pct = int(100.0 * double(done) / double(total_));
  const double secs =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  // The estimate of the time left, from the mean rate so far.
  char eta[32] = "";
  if (!final && done > 0 && done < total_)
    std::snprintf(eta, sizeof eta, ", ETA %.0f s", secs * double(total_ - done) / double(done));
  if (tty_) {
    if (pct == last_percent_ && !final) return;
    last_percent_ = pct;
    const int width = 30, fill = pct * width / 100;
    std::fprintf(stderr, "\r%-12s [%.*s%*s] %3d%% %6.1fs%-14s", label_.c_str(), fill,
                 "##############################", width - fill, "", pct, secs, eta);
    if (final) std::fputc('\n', stderr);
  } else {
    // Plain lines, every 25%, and at the end.
    const int step = pct / 25;
    if (step == last_percent_ && !final) return;
    last_percent_ = step;
    if (final || pct < 100) std::fprintf(stderr, "%s: %d%% (%.1f s%s)\n", label_.c_str(), pct, secs, eta);
  }
  std::fflush(stderr);
}

}  // namespace sltwin
