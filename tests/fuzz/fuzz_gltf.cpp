// glTF import: the bytes are a .gltf (JSON) file, or a .glb where they start with its magic.
#include <cstring>

#include "fuzz_support.h"
#include "sltwin/mesh/mesh.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const bool glb = size >= 4 && std::memcmp(data, "glTF", 4) == 0;
  const std::filesystem::path p = sltwin::fuzz::scratch() / (glb ? "m.glb" : "m.gltf");
  sltwin::fuzz::write_bytes(p, data, size);
  return sltwin::fuzz::run([&] { (void)sltwin::mesh::load_gltf(p.string()); });
}
