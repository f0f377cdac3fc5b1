// Running the sltwin executable from a test: exit code and stderr.
#pragma once
#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

namespace sltwin::test {

struct Run {
  int code;
  std::string err;
};

// `sltwin -q ARGS`, stdout discarded, stderr captured through a file in `tmp`.
inline Run run_sltwin(const std::filesystem::path& tmp, const std::string& args, bool quiet = true) {
  const std::filesystem::path errf = tmp / "stderr.txt";
  const std::string cmd = std::string(SLTWIN_EXE) + (quiet ? " -q " : " ") + args + " >/dev/null 2>" + errf.string();
  const int st = std::system(cmd.c_str());
  std::ifstream in(errf);
  return {WIFEXITED(st) ? WEXITSTATUS(st) : -1, std::string(std::istreambuf_iterator<char>(in), {})};
}

}  // namespace sltwin::test
