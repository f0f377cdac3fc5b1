// `sltwin capture`, `sltwin live` and `sltwin mems-emulator`: the hardware path. Stacks come
// from a FrameSource (genicam, replay or sim) and go through the same reconstruction and
// localization as everything else.
#pragma once
#include <memory>
#include <string>
#include <vector>

#include "sltwin/live/frame_source.h"
#include "sltwin/live/genicam.h"
#include "sltwin/recon/recon.h"
#include "track.h"

namespace sltwin::app {

struct SourceArgs {
  std::string source;                 // genicam:ADDR_L,ADDR_R | replay:DIR[,DIR...] | sim:SCENE.yaml
  std::string projector = "sim";      // sim | mems:HOST:PORT
  std::string rig;                    // patterns and wavelength (default calib/prototype.yaml)
  live::GenicamOptions genicam;       // addresses and patterns are filled from source and rig
  double exposure_us = 5000, frame_timeout_ms = 1000, pair_tolerance_ms = 5;
  int threads = 0;
};

// The kind of a source spec and the rest (InputError naming "source" for anything else).
std::pair<std::string, std::string> source_kind(const std::string& spec);
// The source a spec names; `projector` receives the projector it drives (kept alive by the
// caller). Throws InputError naming the option.
std::unique_ptr<live::FrameSource> make_source(SourceArgs& a, std::unique_ptr<live::Projector>& projector);

// capture: one stack from the source, written atomically to `out` with calib.yaml copied
// from `calib` when given. Returns a summary.
nlohmann::json run_capture(SourceArgs& a, const std::string& out, const std::string& calib);

struct LiveArgs {
  std::string model, init;  // localize and track this object (glTF, metres) from this pose; empty: no localization
  std::string calib;   // calibration (default: each replayed stack's calib.yaml)
  std::string out;     // where every Nth reconstruction goes (OUT/NNNNNN/); empty: none
  int every = 0;       // write each Nth result (0: none)
  int count = 0;       // stop after this many stacks (0: until the source ends or SIGINT)
};

// live: capture -> reconstruct continuously; prints each stage's rate and latency per stack.
// With a model, each reconstruction is localized by the tracker (`sltwin track`'s options).
nlohmann::json run_live(SourceArgs& a, const LiveArgs& l, const recon::ReconOptions& opt, const TrackArgs& track = {});

// mems-emulator: serves the mems protocol on 127.0.0.1:port until SIGINT or SIGTERM.
int run_mems_emulator(int port, double settle_ms);

}  // namespace sltwin::app
