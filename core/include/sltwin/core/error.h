// Error types shared by every module.
// InputError means "the user gave us something wrong" (exit code 2): it always names
// the file and the field. Anything else that escapes is an internal failure (exit 1).
#pragma once
#include <stdexcept>
#include <string>

namespace sltwin {

class InputError : public std::runtime_error {
 public:
  InputError(std::string file, std::string field, const std::string& message, int line = -1);
  const std::string& file() const { return file_; }
  const std::string& field() const { return field_; }
  int line() const { return line_; }

 private:
  std::string file_, field_;
  int line_;
};

[[noreturn]] void throw_input(const std::string& file, const std::string& field,
                              const std::string& message, int line = -1);

}  // namespace sltwin
