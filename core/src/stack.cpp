#include "sltwin/core/stack.h"
#include "sltwin/core/limits.h"

#include <cmath>
#include <cstdio>
#include <limits>
#include <type_traits>

#include "sltwin/core/error.h"
#include "sltwin/core/io.h"

namespace sltwin {

std::string frame_name(int index) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%03d.png", index);
  return buf;
}

nlohmann::json to_json(const StackMeta& m) {
  nlohmann::json j;
  j["format"] = "sltwin-stack";
  j["format_version"] = StackMeta::kFormatVersion;
  j["source"] = m.source;
  if (!m.written_by.empty()) j["written_by"] = m.written_by;
  j["seed"] = m.seed;
  j["image_size"] = {m.width, m.height};
  j["bit_depth"] = m.bit_depth;
  j["frame_count"] = m.frames.size();
  j["exposure_s"] = m.exposure_s;
  j["frame_period_s"] = m.frame_period_s;
  j["wavelength_m"] = m.wavelength_m;
  nlohmann::json cams = nlohmann::json::array();
  for (std::size_t i = 0; i < m.camera_names.size(); ++i)
    cams.push_back({{"name", m.camera_names[i]},
                    {"model", m.camera_models.at(i)},
                    {"serial", m.camera_serials.at(i)}});
  j["cameras"] = cams;
  nlohmann::json frames = nlohmann::json::array();
  for (const auto& f : m.frames)
    frames.push_back({{"index", f.index},
                      {"timestamp_s", f.timestamp_s},
                      {"exposure_s", f.exposure_s},
                      {"projector",
                       {{"tilt_rad", f.projector.tilt_rad},
                        {"piston_m", f.projector.piston_m},
                        {"frequency_cycles_per_rad", f.projector.frequency_cycles_per_rad},
                        {"phase_rad", f.projector.phase_rad}}}});
  j["frames"] = frames;
  j["extra"] = m.extra;
  return j;
}

namespace {
template <class T>
T field(const nlohmann::json& j, const char* key, const std::string& file, const std::string& path) {
  const std::string name = path.empty() ? key : path + "." + key;
  if (!j.is_object() || !j.contains(key)) throw_input(file, name, "required field is missing");
  const nlohmann::json& v = j.at(key);
  if constexpr (std::is_integral_v<T> && !std::is_same_v<T, bool>) {
    // Exact integers only: no silent truncation of 3.7 or of an out-of-range value.
    if (!v.is_number_integer()) throw_input(file, name, "must be an integer");
    const bool fits = v.is_number_unsigned()
                          ? v.get<std::uint64_t>() <= std::uint64_t(std::numeric_limits<T>::max())
                          : (v.get<std::int64_t>() >= std::int64_t(std::numeric_limits<T>::min()) &&
                             (v.get<std::int64_t>() < 0 ||
                              std::uint64_t(v.get<std::int64_t>()) <= std::uint64_t(std::numeric_limits<T>::max())));
    if (!fits) throw_input(file, name, "is out of range");
    return v.get<T>();
  } else {
    try {
      T out = v.get<T>();
      if constexpr (std::is_floating_point_v<T>)
        if (!std::isfinite(out)) throw_input(file, name, "must be finite");
      return out;
    } catch (const nlohmann::json::exception&) {
      throw_input(file, name, "has the wrong type");
    }
  }
}
// Within a format version the keys are fixed: one that is not known is a misspelling or a field
// this reader would drop, so it is refused (`extra` holds the producer's free-form notes).
void check_keys(const nlohmann::json& j, std::initializer_list<const char*> known, const std::string& file,
                const std::string& path) {
  if (!j.is_object()) throw_input(file, path.empty() ? "<root>" : path, "expected a JSON object");
  for (auto it = j.begin(); it != j.end(); ++it) {
    bool ok = false;
    for (const char* k : known) ok = ok || it.key() == k;
    if (!ok) {
      std::string names;
      for (const char* k : known) names += (names.empty() ? "" : ", ") + std::string(k);
      throw_input(file, path.empty() ? it.key() : path + "." + it.key(),
                  "unknown key in format_version " + std::to_string(StackMeta::kFormatVersion) + " (known: " + names + ")");
    }
  }
}
}  // namespace

StackMeta stack_meta_from_json(const nlohmann::json& j, const std::string& file) {
  StackMeta m;
  if (field<std::string>(j, "format", file, "") != "sltwin-stack")
    throw_input(file, "format", "expected \"sltwin-stack\"");
  const int version = field<int>(j, "format_version", file, "");
  if (version > StackMeta::kFormatVersion)
    throw_input(file, "format_version",
                "written by a newer sltwin (format_version " + std::to_string(version) + "; this build reads " +
                    std::to_string(StackMeta::kFormatVersion) + ")");
  if (version != StackMeta::kFormatVersion)
    throw_input(file, "format_version",
                "unsupported version " + std::to_string(version) + " (this build reads " +
                    std::to_string(StackMeta::kFormatVersion) + ")");
  check_keys(j,
             {"format", "format_version", "source", "written_by", "seed", "image_size", "bit_depth", "frame_count",
              "exposure_s", "frame_period_s", "wavelength_m", "cameras", "frames", "extra"},
             file, "");
  m.source = field<std::string>(j, "source", file, "");
  if (j.contains("written_by")) m.written_by = field<std::string>(j, "written_by", file, "");
  m.seed = field<std::uint64_t>(j, "seed", file, "");
  const auto size = field<std::vector<double>>(j, "image_size", file, "");
  if (size.size() != 2) throw_input(file, "image_size", "expected [width, height]");
  if (const std::string p = limits::image_size_problem(size[0], size[1]); !p.empty())
    throw_input(file, "image_size", p);
  m.width = int(size[0]);
  m.height = int(size[1]);
  m.bit_depth = field<int>(j, "bit_depth", file, "");
  if (m.bit_depth < 8 || m.bit_depth > 16) throw_input(file, "bit_depth", "must be 8..16");
  m.exposure_s = field<double>(j, "exposure_s", file, "");
  m.frame_period_s = field<double>(j, "frame_period_s", file, "");
  m.wavelength_m = field<double>(j, "wavelength_m", file, "");
  const int count = field<int>(j, "frame_count", file, "");
  limits::check_stack_size(file, "frame_count", m.width, m.height, count);
  const auto frames = field<nlohmann::json>(j, "frames", file, "");
  if (!frames.is_array()) throw_input(file, "frames", "expected a list");
  if (int(frames.size()) != count)
    throw_input(file, "frames", "has " + std::to_string(frames.size()) +
                                    " entries but frame_count is " + std::to_string(count));
  if (count < 3) throw_input(file, "frame_count", "at least 3 frames are needed");
  for (int i = 0; i < count; ++i) {
    const std::string p = "frames[" + std::to_string(i) + "]";
    check_keys(frames[i], {"index", "timestamp_s", "exposure_s", "projector"}, file, p);
    FrameInfo f;
    f.index = field<int>(frames[i], "index", file, p);
    f.timestamp_s = field<double>(frames[i], "timestamp_s", file, p);
    f.exposure_s = field<double>(frames[i], "exposure_s", file, p);
    const auto pj = field<nlohmann::json>(frames[i], "projector", file, p);
    check_keys(pj, {"tilt_rad", "piston_m", "frequency_cycles_per_rad", "phase_rad"}, file, p + ".projector");
    f.projector.tilt_rad = field<double>(pj, "tilt_rad", file, p + ".projector");
    f.projector.piston_m = field<double>(pj, "piston_m", file, p + ".projector");
    f.projector.frequency_cycles_per_rad =
        field<double>(pj, "frequency_cycles_per_rad", file, p + ".projector");
    f.projector.phase_rad = field<double>(pj, "phase_rad", file, p + ".projector");
    if (f.index != i) throw_input(file, p + ".index", "frames must be numbered 0..N-1 in order");
    m.frames.push_back(f);
  }
  if (j.contains("cameras")) {
    const auto& cams = j.at("cameras");
    if (!cams.is_array() || cams.size() != 2)
      throw_input(file, "cameras", "expected a list of 2 cameras");
    for (int c = 0; c < 2; ++c) {
      const std::string p = "cameras[" + std::to_string(c) + "]";
      check_keys(cams[c], {"name", "model", "serial"}, file, p);
      m.camera_names[c] = field<std::string>(cams[c], "name", file, p);
      m.camera_models[c] = field<std::string>(cams[c], "model", file, p);
      m.camera_serials[c] = field<std::string>(cams[c], "serial", file, p);
    }
  }
  if (j.contains("extra")) m.extra = j.at("extra");
  return m;
}

void write_stack_frames(const std::filesystem::path& dir, const StackMeta& meta,
                        const std::vector<ImageU16>& left, const std::vector<ImageU16>& right) {
  namespace fs = std::filesystem;
  if (left.size() != meta.frames.size() || right.size() != meta.frames.size())
    throw std::logic_error("write_stack_frames: frame count differs from metadata");
  fs::create_directories(dir / "left");
  fs::create_directories(dir / "right");
  for (std::size_t i = 0; i < left.size(); ++i) {
    write_png16(dir / "left" / frame_name(int(i)), left[i]);
    write_png16(dir / "right" / frame_name(int(i)), right[i]);
  }
  write_json(dir / "stack.json", to_json(meta));
}

Stack read_stack(const std::filesystem::path& dir) {
  namespace fs = std::filesystem;
  if (!path_is_directory(dir)) throw_input(dir.string(), "", "stack directory does not exist");
  Stack s;
  s.dir = dir;
  const fs::path meta_file = dir / "stack.json";
  if (!path_exists(meta_file)) throw_input(meta_file.string(), "", "file is missing");
  s.meta = stack_meta_from_json(read_json(meta_file), meta_file.string());
  const int n = int(s.meta.frames.size());
  const int maxdn = (1 << s.meta.bit_depth) - 1;
  for (int cam = 0; cam < 2; ++cam) {
    auto& frames = cam == 0 ? s.left : s.right;
    const char* sub = cam == 0 ? "left" : "right";
    for (int i = 0; i < n; ++i) {
      const fs::path p = dir / sub / frame_name(i);
      if (!path_exists(p))
        throw_input(p.string(), std::string(sub) + "/" + frame_name(i),
                    "frame is missing (stack.json lists " + std::to_string(n) + " frames)");
      // The header's size first, so a frame that does not fit is refused before it is decoded.
      if (const auto sz = png_size(p); sz && (sz->first != s.meta.width || sz->second != s.meta.height))
        throw_input(p.string(), "image_size",
                    "image is " + std::to_string(sz->first) + "x" + std::to_string(sz->second) +
                        " but stack.json says " + std::to_string(s.meta.width) + "x" +
                        std::to_string(s.meta.height));
      ImageU16 img = read_png16(p);
      if (!img.same_size(s.meta.width, s.meta.height))
        throw_input(p.string(), "image_size",
                    "image is " + std::to_string(img.width) + "x" + std::to_string(img.height) +
                        " but stack.json says " + std::to_string(s.meta.width) + "x" +
                        std::to_string(s.meta.height));
      for (auto v : img.data)
        if (v > maxdn) {
          throw_input(p.string(), "bit_depth",
                      "pixel value " + std::to_string(v) + " exceeds the declared bit depth");
        }
      frames.push_back(std::move(img));
    }
  }
  return s;
}

}  // namespace sltwin
