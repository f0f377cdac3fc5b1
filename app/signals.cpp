#include "signals.h"

#include <fcntl.h>
#include <spawn.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <mutex>
#include <set>
#include <thread>

#include "sltwin/core/output.h"

namespace sltwin::app {

namespace {

int g_pipe[2] = {-1, -1};

struct State {
  std::mutex m;
  std::function<void()> on_interrupt;
  bool interrupted = false;
  bool stopping = false;
  std::set<pid_t> workers;
};
State& state() {
  static State s;
  return s;
}

extern "C" void on_signal(int sig) {
  const int saved = errno;
  const unsigned char b = static_cast<unsigned char>(sig);
  [[maybe_unused]] const ssize_t n = ::write(g_pipe[1], &b, 1);
  errno = saved;
}

// Workers get SIGTERM and up to 5 s to remove their own temporaries; then SIGKILL.
void stop_workers(const std::set<pid_t>& workers) {
  for (pid_t p : workers) ::kill(p, SIGTERM);
  std::set<pid_t> left = workers;
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while (!left.empty() && std::chrono::steady_clock::now() < until) {
    for (auto it = left.begin(); it != left.end();) {
      int st = 0;
      const pid_t r = ::waitpid(*it, &st, WNOHANG);
      // Reaped here, or already reaped by the executor's own wait.
      if (r == *it || (r < 0 && errno == ECHILD)) it = left.erase(it);
      else ++it;
    }
    if (!left.empty()) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  for (pid_t p : left) ::kill(p, SIGKILL);
}

void watch() {
  for (;;) {
    unsigned char b = 0;
    const ssize_t n = ::read(g_pipe[0], &b, 1);
    if (n < 0 && errno == EINTR) continue;
    if (n != 1) return;
    const int sig = b;
    std::function<void()> graceful;
    std::set<pid_t> workers;
    {
      std::lock_guard<std::mutex> l(state().m);
      if (state().on_interrupt && !state().interrupted) {
        state().interrupted = true;
        graceful = state().on_interrupt;
      } else {
        state().stopping = true;  // no worker starts from now on
      }
      workers = state().workers;
    }
    if (graceful) {
      graceful();
      continue;
    }
    stop_workers(workers);
    remove_active_temporaries();
    ::_exit(128 + sig);
  }
}

}  // namespace

void install_signal_watcher() {
  if (::pipe2(g_pipe, O_CLOEXEC) != 0) return;  // without a pipe, signals keep their defaults
  struct sigaction sa {};
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = SA_RESTART;
  for (int s : {SIGINT, SIGTERM, SIGHUP}) ::sigaction(s, &sa, nullptr);
  std::thread(watch).detach();
}

void set_interrupt_handler(std::function<void()> on_interrupt) {
  std::lock_guard<std::mutex> l(state().m);
  state().on_interrupt = std::move(on_interrupt);
  state().interrupted = false;
}

pid_t spawn_worker(const char* exe, char* const argv[], char* const envp[]) {
  {
    std::lock_guard<std::mutex> l(state().m);
    if (!state().stopping) {
      pid_t pid = 0;
      const int err = ::posix_spawn(&pid, exe, nullptr, nullptr, argv, envp);
      if (err != 0) {
        errno = err;
        return -1;
      }
      state().workers.insert(pid);
      return pid;
    }
  }
  hold_if_stopping();
  return -1;
}

void hold_if_stopping() {
  bool stopping = false;
  {
    std::lock_guard<std::mutex> l(state().m);
    stopping = state().stopping;
  }
  if (stopping)
    for (;;) ::pause();
}

void remove_worker(pid_t pid) {
  std::lock_guard<std::mutex> l(state().m);
  state().workers.erase(pid);
}

void follow_parent() {
  const char* v = std::getenv(kParentPidVar);
  if (!v || !*v) return;
  const long parent = std::strtol(v, nullptr, 10);
  ::prctl(PR_SET_PDEATHSIG, SIGTERM);
  if (parent > 0 && ::getppid() != pid_t(parent)) ::_exit(128 + SIGTERM);  // the parent died before prctl
  ::unsetenv(kParentPidVar);
}

}  // namespace sltwin::app
