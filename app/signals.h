// SIGINT, SIGTERM and SIGHUP for the command line. A watcher thread takes them (the handler
// itself only writes the signal number to a pipe), stops worker processes, removes this
// process's temporaries (core/output.h) and exits with 128 + the signal number. A command
// that stops gracefully (live, the MEMS emulator) sets an interrupt handler: the first signal
// calls it, a second one ends the process as above.
#pragma once
#include <sys/types.h>

#include <functional>

namespace sltwin::app {

// At the start of main, before any thread exists.
void install_signal_watcher();
// The graceful stop for the first signal (empty: none). Must be quick and thread-safe.
void set_interrupt_handler(std::function<void()> on_interrupt);
// Starts a worker process (posix_spawn) that gets SIGTERM, and is waited for, before this
// process exits on a signal. Once a signal is being handled no worker starts: the caller waits
// there for the process to end.
pid_t spawn_worker(const char* exe, char* const argv[], char* const envp[]);
void remove_worker(pid_t pid);
// Blocks for good once a signal is being handled (the watcher ends the process with 128 + the
// signal), so that a command failing because its temporaries were removed under it neither
// reports that failure nor exits with another status.
void hold_if_stopping();
// In a worker started by add_worker's owner: die with the parent (PR_SET_PDEATHSIG), and exit
// at once if the parent is already gone. Reads SLTWIN_PARENT_PID; does nothing without it.
void follow_parent();
// The environment variable that follow_parent() reads, for the executor.
inline constexpr const char* kParentPidVar = "SLTWIN_PARENT_PID";

}  // namespace sltwin::app
