#include "sltwin/core/error.h"

namespace sltwin {
namespace {
std::string format(const std::string& file, const std::string& field, const std::string& msg,
                   int line) {
  std::string s;
  s.append(file.empty() ? "<input>" : file);
  if (line >= 0) s.append(":").append(std::to_string(line));
  s.append(": ");
  if (!field.empty()) s.append("field '").append(field).append("': ");
  s.append(msg);
  return s;
}
}  // namespace

InputError::InputError(std::string file, std::string field, const std::string& message, int line)
    : std::runtime_error(format(file, field, message, line)),
      file_(std::move(file)),
      field_(std::move(field)),
      line_(line) {}

void throw_input(const std::string& file, const std::string& field, const std::string& message,
                 int line) {
  throw InputError(file, field, message, line);
}
}  // namespace sltwin
