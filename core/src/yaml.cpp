#include "sltwin/core/yaml.h"

#include <yaml-cpp/eventhandler.h>
#include "sltwin/core/input_file.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <map>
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
  // Bounded: no directory, device or oversized file; a FIFO with a timeout (docs/limits.md).
  return load_string(read_input_file(file, FileKind::yaml), file);
}

namespace {
int line_of(const YAML::Mark& m) { return m.line >= 0 ? m.line + 1 : -1; }

// The whole tree after parsing: a key given twice in one mapping (yaml-cpp keeps both pairs,
// and a lookup sees only the first), a merge key (yaml-cpp reads `<<` as a plain key) and an
// alias inside the node it names (a cycle) are refused. An aliased node shares the mark of its
// anchor, so each collection is walked once: repeated aliases cost nothing.
struct TreeCheck {
  const std::string& file;
  std::set<int> done;        // marks (character offsets) of collections already walked
  std::vector<int> open;     // marks of the collections being walked (the path from the root)
  void walk(const YAML::Node& n, const std::string& path) {
    if (!n.IsMap() && !n.IsSequence()) return;
    const int at = n.Mark().pos;
    if (std::find(open.begin(), open.end(), at) != open.end())
      throw_input(file, path.empty() ? "<root>" : path, "an alias refers to a node that contains it (a cycle)",
                  line_of(n.Mark()));
    if (at >= 0 && !done.insert(at).second) return;
    constexpr std::size_t kMaxDepth = 1000;
    if (open.size() >= kMaxDepth)
      throw_input(file, path, "is nested more than " + std::to_string(kMaxDepth) + " levels deep", line_of(n.Mark()));
    open.push_back(at);
    if (n.IsSequence()) {
      std::size_t i = 0;
      for (const YAML::Node& e : n) walk(e, path + "[" + std::to_string(i++) + "]");
    } else {
      std::map<std::string, int> seen;  // key -> line of its first occurrence
      for (const auto& kv : n) {
        if (!kv.first.IsScalar()) {
          walk(kv.first, path.empty() ? "?" : path + ".?");
          walk(kv.second, path.empty() ? "?" : path + ".?");
          continue;
        }
        const std::string& k = kv.first.Scalar();
        const std::string field = path.empty() ? k : path + "." + k;
        const int line = line_of(kv.first.Mark());
        if (k == "<<" && kv.first.Tag() == "?")  // plain: a merge key; quoted, a name
          throw_input(file, field, "YAML merge keys (<<) are not supported: write the keys out", line);
        const auto [it, fresh] = seen.emplace(k, line);
        if (!fresh)
          throw_input(file, field,
                      "given twice: lines " + std::to_string(it->second) + " and " + std::to_string(line) +
                          " (a key may not appear more than once in a mapping)",
                      line);
        walk(kv.second, field);
      }
    }
    open.pop_back();
  }
};
}  // namespace

namespace {
// Counts the documents of a text without building them.
struct DocumentCounter : YAML::EventHandler {
  void OnDocumentStart(const YAML::Mark&) override {}
  void OnDocumentEnd() override {}
  void OnNull(const YAML::Mark&, YAML::anchor_t) override {}
  void OnAlias(const YAML::Mark&, YAML::anchor_t) override {}
  void OnScalar(const YAML::Mark&, const std::string&, YAML::anchor_t, const std::string&) override {}
  void OnSequenceStart(const YAML::Mark&, const std::string&, YAML::anchor_t, YAML::EmitterStyle::value) override {}
  void OnSequenceEnd() override {}
  void OnMapStart(const YAML::Mark&, const std::string&, YAML::anchor_t, YAML::EmitterStyle::value) override {}
  void OnMapEnd() override {}
};
}  // namespace

YamlReader YamlReader::load_string(const std::string& text, const std::string& name) {
  // The first document, as YAML::Load reads it; then whether anything follows it. Never
  // YAML::LoadAll: yaml-cpp 0.7's parser can yield empty documents without end after some
  // malformed text (found by fuzz_scene and fuzz_calibration), so at most two are asked for.
  YAML::Node first;
  try {
    first = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    throw_input(name, "", "malformed YAML: " + e.msg, e.mark.line >= 0 ? e.mark.line + 1 : -1);
  }
  std::vector<YAML::Node> docs{first};
  try {
    std::istringstream in(text);
    YAML::Parser parser(in);
    DocumentCounter counter;
    if (parser.HandleNextDocument(counter) && parser.HandleNextDocument(counter)) docs.emplace_back();
  } catch (const YAML::Exception& e) {
    // The first document parsed (above): the error lies in what follows it, which Load alone
    // would have dropped unread.
    if (first && !first.IsNull()) YamlReader(first, name, "");  // a root that is not a mapping says so
    throw_input(name, "", "malformed YAML after the end of the document: " + e.msg,
                e.mark.line >= 0 ? e.mark.line + 1 : -1);
  }
  // One file is one document: YAML::Load would read the first and drop the rest unseen.
  if (docs.size() > 1) {
    // The line of the marker that starts the second document (an empty one has no mark).
    int line = -1;
    {
      std::size_t pos = 0;
      int n = 1, markers = 0;
      bool content = false;
      while (pos <= text.size()) {
        const std::size_t end = std::min(text.find('\n', pos), text.size());
        const std::string l = text.substr(pos, end - pos);
        if (l.rfind("---", 0) == 0 && (l.size() == 3 || l[3] == ' ' || l[3] == '\t' || l[3] == '\r')) {
          if (content || ++markers > 1) {
            line = n;
            break;
          }
        } else if (!l.empty() && l[0] != '#' && l[0] != '%' && l.find_first_not_of(" \t\r") != std::string::npos) {
          content = true;
        }
        pos = end + 1;
        ++n;
      }
    }
    throw_input(name, "",
                line > 0 ? "holds more than one YAML document (a second one starts at the --- marker on line " +
                               std::to_string(line) + "): one file is one document"
                         : std::string("holds text after the first YAML document that reads as more documents: one file is "
                                       "one document"),
                line);
  }
  const YAML::Node root = docs.empty() ? YAML::Node() : docs[0];
  if (!root || root.IsNull()) throw_input(name, "", "file is empty");
  TreeCheck{name, {}, {}}.walk(root, "");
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
