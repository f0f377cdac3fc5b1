// Scene YAML: the bytes are a scene file in scenes/ (relative paths resolve there, so the
// shipped scenes and models serve as seeds), loaded and validated whole.
#include "fuzz_support.h"
#include "sltwin/scenes/scene.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  return sltwin::fuzz::run([&] {
    const sltwin::scenes::Scene s = sltwin::scenes::load_scene_text(text, sltwin::scenes::scenes_dir() + "/fuzz.yaml", "fuzz.yaml");
    (void)sltwin::scenes::resolved_yaml(s);
  });
}
