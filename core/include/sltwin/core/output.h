// The output rule: every file and directory sltwin writes goes to a temporary name first and
// is renamed into place when complete.
#pragma once
#include <filesystem>
#include <string>

namespace sltwin {

namespace fs = std::filesystem;

// Write text to path atomically (temporary name in the same directory, then rename).
void write_text_atomic(const fs::path& path, const std::string& text);

// A directory written under a temporary name and renamed into place by commit().
// If commit() is never called (an exception), the temporary directory is removed, so
// no partial output is ever left behind.
class OutputDir {
 public:
  explicit OutputDir(fs::path final_path);
  ~OutputDir();
  OutputDir(const OutputDir&) = delete;
  OutputDir& operator=(const OutputDir&) = delete;
  const fs::path& tmp() const { return tmp_; }
  const fs::path& final_path() const { return final_; }
  fs::path operator/(const std::string& rel) const { return tmp_ / rel; }
  void commit();

 private:
  fs::path final_, tmp_;
  bool committed_ = false;
};

}  // namespace sltwin
