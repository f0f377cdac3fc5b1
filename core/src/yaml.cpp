#include "sltwin/core/yaml.h"

#include <cmath>
#include <cstdint>
#include <type_traits>
#include <fstream>
#include <sstream>

namespace sltwin {

YamlReader::YamlReader(YAML::Node node, std::string file, std::string path)
    : node_(std::move(node)),
      file_(std::move(file)),
      path_(std::move(path)),
      used_(std::make_shared<std::set<std::string>>()) {
  if (!node_.IsMap())
    throw_input(file_, path_.empty() ? "<root>" : path_, "expected a mapping of keys",
                node_.Mark().line >= 0 ? node_.Mark().line + 1 : -1);
}

YamlReader YamlReader::load_file(const std::string& file) {
  std::ifstream in(file);
  if (!in) throw_input(file, "", "cannot open file");
  std::stringstream ss;
  ss << in.rdbuf();
  return load_string(ss.str(), file);
}

YamlReader YamlReader::load_string(const std::string& text, const std::string& name) {
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    throw_input(name, "", "malformed YAML: " + e.msg, e.mark.line >= 0 ? e.mark.line + 1 : -1);
  }
  if (!root || root.IsNull()) throw_input(name, "", "file is empty");
  return YamlReader(root, name, "");
}

bool YamlReader::has(const std::string& key) const {
  const YAML::Node n = node_[key];
  if (n) used_->insert(key);
  return bool(n);
}

int YamlReader::line(const std::string& key) const {
  const YAML::Node n = node_[key];
  if (n && n.Mark().line >= 0) return n.Mark().line + 1;
  return node_.Mark().line >= 0 ? node_.Mark().line + 1 : -1;
}

void YamlReader::fail(const std::string& key, const std::string& message) const {
  throw_input(file_, field(key), message, line(key));
}

template <class T>
T YamlReader::get(const std::string& key) const {
  const YAML::Node n = node_[key];
  if (!n) fail(key, "required field is missing");
  used_->insert(key);
  T v;
  try {
    v = n.as<T>();
  } catch (const YAML::Exception&) {
    fail(key, "has the wrong type");
  }
  // No quantity of a scene, camera, material or config is NaN or infinite (.nan, .inf).
  if constexpr (std::is_same_v<T, double>) {
    if (!std::isfinite(v)) fail(key, "must be a finite number");
  } else if constexpr (std::is_same_v<T, std::vector<double>>) {
    for (double x : v)
      if (!std::isfinite(x)) fail(key, "must hold finite numbers");
  }
  return v;
}

template double YamlReader::get<double>(const std::string&) const;
template int YamlReader::get<int>(const std::string&) const;
template bool YamlReader::get<bool>(const std::string&) const;
template std::string YamlReader::get<std::string>(const std::string&) const;
template std::uint64_t YamlReader::get<std::uint64_t>(const std::string&) const;
template std::vector<double> YamlReader::get<std::vector<double>>(const std::string&) const;
template std::vector<std::string> YamlReader::get<std::vector<std::string>>(
    const std::string&) const;

YamlReader YamlReader::child(const std::string& key) const {
  const YAML::Node n = node_[key];
  if (!n) fail(key, "required section is missing");
  used_->insert(key);
  if (!n.IsMap()) fail(key, "expected a mapping of keys");
  return YamlReader(n, file_, field(key));
}

std::optional<YamlReader> YamlReader::opt_child(const std::string& key) const {
  if (!has(key)) return std::nullopt;
  return child(key);
}

std::vector<YamlReader> YamlReader::seq(const std::string& key) const {
  const YAML::Node n = node_[key];
  if (!n) fail(key, "required list is missing");
  used_->insert(key);
  if (!n.IsSequence()) fail(key, "expected a list");
  std::vector<YamlReader> out;
  for (std::size_t i = 0; i < n.size(); ++i) {
    const std::string p = field(key) + "[" + std::to_string(i) + "]";
    if (!n[i].IsMap())
      throw_input(file_, p, "expected a mapping of keys", n[i].Mark().line + 1);
    out.emplace_back(n[i], file_, p);
  }
  return out;
}

Eigen::Vector3d YamlReader::vec3(const std::string& key) const {
  const auto v = get<std::vector<double>>(key);
  if (v.size() != 3) fail(key, "expected a list of 3 numbers");
  return {v[0], v[1], v[2]};
}

Eigen::Vector2d YamlReader::vec2(const std::string& key) const {
  const auto v = get<std::vector<double>>(key);
  if (v.size() != 2) fail(key, "expected a list of 2 numbers");
  return {v[0], v[1]};
}

void YamlReader::finish() const {
  for (auto it = node_.begin(); it != node_.end(); ++it) {
    if (!it->first.IsScalar()) throw_input(file_, field("?"), "a key must be a plain name, not a list or map", it->first.Mark().line + 1);
    const std::string k = it->first.as<std::string>();
    if (!used_->count(k))
      throw_input(file_, field(k), "unknown key", it->first.Mark().line + 1);
  }
}

}  // namespace sltwin
