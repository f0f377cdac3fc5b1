#include "sltwin/core/output.h"

#include <unistd.h>

#include <atomic>
#include <chrono>
#include <fstream>
#include <sstream>

namespace sltwin {

namespace {
std::string unique_suffix() {
  static std::atomic<unsigned> counter{0};
  const auto t = std::chrono::steady_clock::now().time_since_epoch().count();
  std::ostringstream s;
  s << ".tmp-" << ::getpid() << "-" << std::hex << (std::uint64_t(t) & 0xffffff) << "-"
    << counter++;
  return s.str();
}
}  // namespace

void write_text_atomic(const fs::path& path, const std::string& text) {
  fs::path tmp = path;
  tmp += unique_suffix();
  {
    std::ofstream out(tmp, std::ios::binary);
    if (!out) throw std::runtime_error("cannot write " + tmp.string());
    out << text;
    if (!out) throw std::runtime_error("cannot write " + tmp.string());
  }
  fs::rename(tmp, path);
}

OutputDir::OutputDir(fs::path final_path) : final_(std::move(final_path)) {
  if (final_.has_filename() == false) final_ = final_.parent_path();
  if (!final_.parent_path().empty()) fs::create_directories(final_.parent_path());
  tmp_ = final_;
  tmp_ += unique_suffix();
  fs::create_directories(tmp_);
}

OutputDir::~OutputDir() {
  if (!committed_) {
    std::error_code ec;
    fs::remove_all(tmp_, ec);
  }
}

void OutputDir::commit() {
  // Move an existing result aside first, so the final name only ever holds a complete
  // directory; the old one is removed afterwards.
  fs::path old;
  if (fs::exists(final_)) {
    old = final_;
    old += unique_suffix();
    fs::rename(final_, old);
  }
  fs::rename(tmp_, final_);
  committed_ = true;
  if (!old.empty()) fs::remove_all(old);
}

}  // namespace sltwin
