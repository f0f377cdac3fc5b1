// Two GigE Vision / GenICam cameras through Aravis, and the projector, as a FrameSource
// (docs/hardware.md). Cameras are opened by IPv4 address (unicast; never broadcast discovery).
#pragma once
#include <memory>
#include <string>
#include <vector>

#include "sltwin/core/stack.h"
#include "sltwin/live/frame_source.h"
#include "sltwin/live/projector.h"

namespace sltwin::live {

struct GenicamOptions {
  std::string left, right;              // IPv4 addresses of the two cameras
  std::string pixel_format = "Mono16";  // Mono8 | Mono12 | Mono16
  int width = 0, height = 0;            // region from the sensor's origin (0: keep the camera's)
  double exposure_s = 5e-3;
  double gain = 0;                      // the camera's Gain (or GainRaw) feature value
  std::string trigger = "software";     // software | line (the projector drives Line0)
  double frame_timeout_s = 1.0;         // per frame, after the trigger
  double pair_tolerance_s = 0.005;      // |host arrival left - right| of one pair
  int frame_retries = 1;                // re-triggers of one frame after a failed buffer
  int packet_size = 0;                  // GVSP packet size in bytes (0: negotiated)
  int reconnect_tries = 1;              // reopenings of a camera that stopped answering
  std::vector<ProjectorState> patterns; // commanded projector state per frame (N frames)
  double wavelength_m = 810e-9;
  double settle_s = 0.002;              // extra wait after the projector's settled ack
};

// Checks what can be checked before any connection (addresses, formats, ranges); throws
// InputError naming the option.
void check(const GenicamOptions& o);

class GenicamSource final : public FrameSource {
 public:
  // Opens both cameras and configures them; throws HardwareError when a camera does not answer
  // or refuses a setting.
  GenicamSource(GenicamOptions opt, Projector& projector);
  ~GenicamSource() override;
  std::string describe() const override;
  // One stack: for each pattern, move the mirror, trigger both cameras, and pair the two
  // frames by trigger index (frame ids consecutive per camera) and host arrival time. A frame
  // that fails (timeout, missing packets) is triggered again up to frame_retries times; a camera
  // that stopped answering is reopened up to reconnect_tries times for the next stack.
  std::optional<Stack> next() override;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// True when this build has Aravis.
bool have_genicam();

}  // namespace sltwin::live
