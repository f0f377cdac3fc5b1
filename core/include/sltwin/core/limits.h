// Resource limits on what an input may ask for, checked where the input is read and before
// anything is allocated for it (docs/limits.md). Each check throws InputError naming the
// file and the field.
#pragma once
#include <cstdint>
#include <string>

namespace sltwin::limits {

inline constexpr int kMaxImageSide = 16384;                 // px, either dimension
inline constexpr std::int64_t kMaxImagePixels = 1LL << 26;  // 67 Mpx per image
inline constexpr int kMaxFrames = 4096;                     // frames in one Stack or pattern set
// Raw samples of one Stack in memory, both cameras (16-bit each): 4 GiB.
inline constexpr std::int64_t kMaxStackSamples = 1LL << 31;

// Input files, per kind (core/input_file.h): a larger file is refused before it is read.
inline constexpr std::int64_t kMaxYamlFileBytes = 64LL << 20;         // scene, camera, material, config
inline constexpr std::int64_t kMaxJsonFileBytes = 64LL << 20;         // stack.json, poses, patterns, plans
inline constexpr std::int64_t kMaxCalibrationFileBytes = 1LL << 20;   // a calibration is a few kB
inline constexpr std::int64_t kMaxGltfFileBytes = 256LL << 20;        // .gltf, .glb and each external buffer
inline constexpr std::int64_t kMaxPngFileBytes = 256LL << 20;         // 2 bytes a pixel at the pixel limit, twice over
inline constexpr std::int64_t kMaxExrFileBytes = 1LL << 30;           // 3 float channels at the pixel limit
inline constexpr std::int64_t kMaxCsvFileBytes = 16LL << 20;          // spectra
// An organised cloud has one 17-byte vertex per rectified pixel.
inline constexpr std::int64_t kMaxPlyVertices = kMaxImagePixels;
inline constexpr std::int64_t kMaxPlyFileBytes = kMaxPlyVertices * 17 + (1LL << 20);
// A FIFO that gives no data for this long is given up.
inline constexpr int kFifoTimeoutMs = 10000;

// Objects in one scene (checked before any is read), and the triangles of all of them.
inline constexpr std::int64_t kMaxSceneObjects = 1000000;
inline constexpr std::int64_t kMaxSceneTriangles = 1LL << 25;

// The renderer (sim/), checked when a render starts, before anything is allocated for it:
// supersamples per camera (W n x H n, n = render.supersampling) and the side and area of the
// lens PSF's FFT (the supersample grid padded by the PSF's reach). Once the first instant is
// traced, before any filtering: the defocus layers (each filtered with its own OTF or pupil),
// also times the FFT area (each layer's OTF is kept). And the speckle lattice cells across one
// footprint, beyond which the footprint is one point's field.
inline constexpr std::int64_t kMaxSupersamples = 1LL << 26;
inline constexpr std::int64_t kMaxFftSide = 1LL << 18;
inline constexpr std::int64_t kMaxFftSamples = 1LL << 27;
inline constexpr int kMaxDefocusLayers = 256;
inline constexpr std::int64_t kMaxDefocusLayerSamples = 1LL << 32;
inline constexpr int kMaxSpeckleFootprintCells = 64;

// One glTF mesh, all its primitives as instanced by its nodes.
inline constexpr std::int64_t kMaxMeshTriangles = 1LL << 24;
inline constexpr std::int64_t kMaxMeshVertices = 1LL << 25;

// What is wrong with a request, or "" when it is within the limits (for loaders that report
// through their own reader, which knows the line).
std::string image_size_problem(double width, double height);
std::string frame_count_problem(double frames);

void check_image_size(const std::string& file, const std::string& field, std::int64_t width, std::int64_t height);
void check_frame_count(const std::string& file, const std::string& field, std::int64_t frames);
// Both of the above, and the Stack's total size.
void check_stack_size(const std::string& file, const std::string& field, std::int64_t width, std::int64_t height,
                      std::int64_t frames);

}  // namespace sltwin::limits
