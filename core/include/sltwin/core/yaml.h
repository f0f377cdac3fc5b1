// Strict YAML reading at the edge of the program: every read names its field, every
// error names file, line and field, and keys nobody asked for are errors (finish()).
#pragma once
#include <yaml-cpp/yaml.h>

#include <Eigen/Core>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "sltwin/core/error.h"

namespace sltwin {

class YamlReader {
 public:
  YamlReader(YAML::Node node, std::string file, std::string path);
  // Parses a whole file; a syntax error becomes an InputError with the line.
  static YamlReader load_file(const std::string& file);
  static YamlReader load_string(const std::string& text, const std::string& name);

  bool has(const std::string& key) const;
  template <class T>
  T get(const std::string& key) const;
  template <class T>
  bool opt(const std::string& key, T& value) const {
    if (!has(key)) return false;
    value = get<T>(key);
    return true;
  }
  YamlReader child(const std::string& key) const;
  std::optional<YamlReader> opt_child(const std::string& key) const;
  // A sequence of maps.
  std::vector<YamlReader> seq(const std::string& key) const;
  Eigen::Vector3d vec3(const std::string& key) const;
  Eigen::Vector2d vec2(const std::string& key) const;

  // Throws on the first key that was never read.
  void finish() const;

  [[noreturn]] void fail(const std::string& key, const std::string& message) const;
  const std::string& file() const { return file_; }
  std::string field(const std::string& key) const { return path_.empty() ? key : path_ + "." + key; }
  int line(const std::string& key) const;
  const YAML::Node& node() const { return node_; }

 private:
  YAML::Node node_;
  std::string file_, path_;
  std::shared_ptr<std::set<std::string>> used_;
};

}  // namespace sltwin
