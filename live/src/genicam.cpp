#include "sltwin/live/genicam.h"

#include <arpa/inet.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <thread>

#include "sltwin/core/error.h"

#ifdef SLTWIN_HAVE_ARAVIS
#include <arv.h>
#endif

namespace sltwin::live {

namespace {

int bits_of(const std::string& pixel_format) {
  if (pixel_format == "Mono8") return 8;
  if (pixel_format == "Mono12") return 12;
  if (pixel_format == "Mono16") return 16;
  return 0;
}

}  // namespace

void check(const GenicamOptions& o) {
  in_addr a{};
  for (const auto* s : {&o.left, &o.right})
    if (inet_pton(AF_INET, s->c_str(), &a) != 1)
      throw InputError("<options>", "source", "camera address '" + *s + "' is not an IPv4 address (cameras are opened by address)");
  if (o.left == o.right) throw InputError("<options>", "source", "the two cameras have the same address " + o.left);
  if (!bits_of(o.pixel_format)) throw InputError("<options>", "pixel-format", "'" + o.pixel_format + "' is not Mono8, Mono12 or Mono16");
  if (!(o.exposure_s >= 1e-6 && o.exposure_s <= 1.0)) throw InputError("<options>", "exposure-us", "must be in [1, 1e6] us");
  if (!(o.gain >= 0 && o.gain <= 48)) throw InputError("<options>", "gain", "must be in [0, 48]");
  if (o.trigger != "software" && o.trigger != "line") throw InputError("<options>", "trigger", "'" + o.trigger + "' is not software or line");
  if (!(o.frame_timeout_s > 0 && o.frame_timeout_s <= 60)) throw InputError("<options>", "frame-timeout-ms", "must be in (0, 60000] ms");
  if (!(o.pair_tolerance_s > 0 && o.pair_tolerance_s <= 1)) throw InputError("<options>", "pair-tolerance-ms", "must be in (0, 1000] ms");
  if (o.frame_retries < 0 || o.frame_retries > 10) throw InputError("<options>", "frame-retries", "must be in [0, 10]");
  if (o.reconnect_tries < 0 || o.reconnect_tries > 10) throw InputError("<options>", "reconnect-tries", "must be in [0, 10]");
  if (o.packet_size != 0 && (o.packet_size < 576 || o.packet_size > 9000))
    throw InputError("<options>", "packet-size", "must be 0 (negotiated) or in [576, 9000] bytes");
  if (o.patterns.empty() || o.patterns.size() > 1000) throw InputError("<options>", "frames", "needs 1..1000 patterns");
  if (o.width < 0 || o.height < 0 || o.width > 65535 || o.height > 65535) throw InputError("<options>", "rig", "image size out of range");
}

#ifdef SLTWIN_HAVE_ARAVIS

bool have_genicam() { return true; }

namespace {

using Clock = std::chrono::steady_clock;

void throw_gerror(GError* err, const std::string& what) {
  if (!err) return;
  const std::string m = what + ": " + err->message;
  g_clear_error(&err);
  throw HardwareError(m);
}

std::string copy_string(const char* s) { return s ? std::string(s) : std::string(); }

const char* status_name(ArvBufferStatus s) {
  switch (s) {
    case ARV_BUFFER_STATUS_SUCCESS: return "success";
    case ARV_BUFFER_STATUS_CLEARED: return "cleared";
    case ARV_BUFFER_STATUS_TIMEOUT: return "timeout";
    case ARV_BUFFER_STATUS_MISSING_PACKETS: return "missing packets";
    case ARV_BUFFER_STATUS_WRONG_PACKET_ID: return "wrong packet id";
    case ARV_BUFFER_STATUS_SIZE_MISMATCH: return "size mismatch";
    case ARV_BUFFER_STATUS_FILLING: return "filling";
    case ARV_BUFFER_STATUS_ABORTED: return "aborted";
    default: return "unknown";
  }
}

struct Camera {
  std::string name, address;
  ArvCamera* cam = nullptr;
  ArvStream* stream = nullptr;
  std::string serial, model;
  std::atomic<bool> lost{false};
  gulong lost_handler = 0;
  guint64 last_id = 0;
  bool have_last = false;

  Camera() = default;
  Camera(const Camera&) = delete;
  Camera& operator=(const Camera&) = delete;
  ~Camera() { close(); }  // also after a half-finished open()

  static void on_control_lost(ArvDevice*, gpointer self) { static_cast<Camera*>(self)->lost = true; }

  void close() {
    if (cam) {
      GError* err = nullptr;
      arv_camera_stop_acquisition(cam, &err);
      g_clear_error(&err);
      if (lost_handler) g_signal_handler_disconnect(arv_camera_get_device(cam), lost_handler);
    }
    if (stream) g_object_unref(stream);
    if (cam) g_object_unref(cam);
    stream = nullptr;
    cam = nullptr;
    lost_handler = 0;
    have_last = false;
  }

  void open(const GenicamOptions& o) {
    close();
    lost = false;
    const std::string who = name + " camera " + address;
    GError* err = nullptr;
    cam = arv_camera_new(address.c_str(), &err);
    if (!cam) throw_gerror(err ? err : g_error_new_literal(g_quark_from_static_string("sltwin"), 0, "no answer"), who);
    serial = copy_string(arv_camera_get_device_serial_number(cam, &err));
    throw_gerror(err, who + ": serial number");
    model = copy_string(arv_camera_get_model_name(cam, &err));
    throw_gerror(err, who + ": model name");
    lost_handler = g_signal_connect(arv_camera_get_device(cam), "control-lost", G_CALLBACK(&Camera::on_control_lost), this);
    if (o.width > 0 && o.height > 0) {
      arv_camera_set_region(cam, 0, 0, o.width, o.height, &err);
      throw_gerror(err, who + ": region " + std::to_string(o.width) + "x" + std::to_string(o.height));
    }
    arv_camera_set_pixel_format_from_string(cam, o.pixel_format.c_str(), &err);
    throw_gerror(err, who + ": PixelFormat " + o.pixel_format);
    arv_camera_set_exposure_time(cam, o.exposure_s * 1e6, &err);
    throw_gerror(err, who + ": exposure");
    arv_camera_set_gain(cam, o.gain, &err);
    throw_gerror(err, who + ": gain");
    arv_camera_set_acquisition_mode(cam, ARV_ACQUISITION_MODE_CONTINUOUS, &err);
    throw_gerror(err, who + ": AcquisitionMode");
    arv_camera_set_trigger(cam, o.trigger == "software" ? "Software" : "Line0", &err);
    throw_gerror(err, who + ": trigger");
    if (o.packet_size > 0) {
      arv_camera_gv_set_packet_size(cam, o.packet_size, &err);
      throw_gerror(err, who + ": packet size");
    }
    const guint payload = arv_camera_get_payload(cam, &err);
    throw_gerror(err, who + ": payload");
    stream = arv_camera_create_stream(cam, nullptr, nullptr, &err);
    if (!stream) throw_gerror(err ? err : g_error_new_literal(g_quark_from_static_string("sltwin"), 0, "no stream"), who + ": stream");
    // Packets lost on the wire are asked for again (GVSP resend), within the frame timeout.
    if (ARV_IS_GV_STREAM(stream)) g_object_set(stream, "packet-resend", ARV_GV_STREAM_PACKET_RESEND_ALWAYS, nullptr);
    for (int i = 0; i < 8; ++i) arv_stream_push_buffer(stream, arv_buffer_new_allocate(payload));
    arv_camera_start_acquisition(cam, &err);
    throw_gerror(err, who + ": AcquisitionStart");
  }

  // Buffers left from an earlier trigger (a late frame) go back to the pool unread.
  void drain() {
    while (ArvBuffer* b = arv_stream_try_pop_buffer(stream)) arv_stream_push_buffer(stream, b);
  }
};

struct Frame {
  ImageU16 image;
  guint64 id = 0, device_ns = 0, host_ns = 0;
};

}  // namespace

struct GenicamSource::Impl {
  GenicamOptions opt;
  Projector& projector;
  Camera cams[2];
  int bits = 16;
  bool need_reopen[2] = {false, false};

  Impl(GenicamOptions o, Projector& p) : opt(std::move(o)), projector(p) {
    cams[0].name = "left";
    cams[0].address = opt.left;
    cams[1].name = "right";
    cams[1].address = opt.right;
    bits = bits_of(opt.pixel_format);
    for (auto& c : cams) c.open(opt);
  }
  ~Impl() {
    for (auto& c : cams) c.close();
  }

  // One frame of camera c after its trigger, or a reason it failed.
  // Buffers that completed before `not_before_ns` (host clock) belong to an earlier trigger and
  // go back to the pool unread.
  bool take(int c, Frame& f, std::string& why, guint64 not_before_ns) {
    Camera& cam = cams[c];
    const auto deadline = Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(opt.frame_timeout_s));
    ArvBuffer* b = nullptr;
    for (;;) {
      const double left = std::chrono::duration<double>(deadline - Clock::now()).count();
      b = left > 0 ? arv_stream_timeout_pop_buffer(cam.stream, guint64(left * 1e6)) : nullptr;
      if (!b || arv_buffer_get_status(b) != ARV_BUFFER_STATUS_SUCCESS || arv_buffer_get_system_timestamp(b) >= not_before_ns) break;
      arv_stream_push_buffer(cam.stream, b);
    }
    if (!b) {
      why = "no frame within " + std::to_string(int(opt.frame_timeout_s * 1000)) + " ms";
      return false;
    }
    const ArvBufferStatus st = arv_buffer_get_status(b);
    if (st != ARV_BUFFER_STATUS_SUCCESS) {
      why = std::string("buffer ") + status_name(st);
      arv_stream_push_buffer(cam.stream, b);
      return false;
    }
    const int w = arv_buffer_get_image_width(b), h = arv_buffer_get_image_height(b);
    size_t size = 0;
    const auto* data = static_cast<const unsigned char*>(arv_buffer_get_data(b, &size));
    const std::size_t bpp = bits == 8 ? 1 : 2;
    if (w <= 0 || h <= 0 || size < std::size_t(w) * std::size_t(h) * bpp) {
      why = "buffer of " + std::to_string(size) + " bytes for " + std::to_string(w) + "x" + std::to_string(h);
      arv_stream_push_buffer(cam.stream, b);
      return false;
    }
    f.image = ImageU16(w, h);
    const unsigned maxdn = (1u << bits) - 1;
    bool over = false;
    for (std::size_t i = 0; i < std::size_t(w) * std::size_t(h); ++i) {
      const unsigned v = bpp == 1 ? data[i] : unsigned(data[2 * i]) | (unsigned(data[2 * i + 1]) << 8);
      over |= v > maxdn;
      f.image.data[i] = static_cast<unsigned short>(v);
    }
    f.id = arv_buffer_get_frame_id(b);
    f.device_ns = arv_buffer_get_timestamp(b);
    f.host_ns = arv_buffer_get_system_timestamp(b);
    arv_stream_push_buffer(cam.stream, b);
    if (over) {
      why = "pixel values beyond " + std::to_string(bits) + " bits (pixel format mismatch)";
      return false;
    }
    return true;
  }

  void trigger(int c) {
    GError* err = nullptr;
    arv_camera_software_trigger(cams[c].cam, &err);
    if (err) need_reopen[c] = true;
    throw_gerror(err, cams[c].name + " camera " + cams[c].address + ": software trigger");
  }

  Stack capture() {
    // Reopen what failed last time (a disconnect), within the budget.
    for (int c = 0; c < 2; ++c) {
      if (!need_reopen[c] && !cams[c].lost) continue;
      if (opt.reconnect_tries == 0)
        throw HardwareError(cams[c].name + " camera " + cams[c].address + " stopped answering and --reconnect-tries is 0");
      std::string last;
      bool ok = false;
      for (int t = 0; t < opt.reconnect_tries && !ok; ++t) {
        if (t > 0) std::this_thread::sleep_for(std::chrono::milliseconds(500));
        try {
          cams[c].open(opt);
          ok = true;
        } catch (const HardwareError& e) {
          last = e.what();
        }
      }
      if (!ok) throw HardwareError("reconnect failed after " + std::to_string(opt.reconnect_tries) + " tries: " + last);
      need_reopen[c] = false;
    }
    const int n = int(opt.patterns.size());
    Stack s;
    s.meta.source = "live";
    s.meta.bit_depth = bits;
    s.meta.camera_models = {cams[0].model, cams[1].model};
    s.meta.camera_serials = {cams[0].serial, cams[1].serial};
    s.meta.wavelength_m = opt.wavelength_m;
    nlohmann::json per_frame = nlohmann::json::array();
    projector.laser(true);
    guint64 t0 = 0;
    // Frame ids are compared within a stack only: an abandoned stack may leave frames behind.
    for (auto& c : cams) c.have_last = false;
    for (int k = 0; k < n; ++k) {
      try {
        frame(k, s, per_frame, t0);
      } catch (const HardwareError& e) {
        try {
          projector.laser(false);
        } catch (const HardwareError&) {
        }
        const std::string m = e.what();
        if (m.rfind("frame ", 0) == 0) throw;
        throw HardwareError("frame " + std::to_string(k) + " of " + std::to_string(n) + ": " + m + "; no stack written");
      }
    }
    projector.laser(false);
    GError* err = nullptr;
    const double exp_l = arv_camera_get_exposure_time(cams[0].cam, &err);
    g_clear_error(&err);
    s.meta.exposure_s = exp_l > 0 ? exp_l * 1e-6 : opt.exposure_s;
    for (auto& fi : s.meta.frames) fi.exposure_s = s.meta.exposure_s;
    s.meta.frame_period_s = n > 1 ? s.meta.frames.back().timestamp_s / (n - 1) : 0.0;
    s.meta.extra = {{"source", "genicam"},
                    {"addresses", {opt.left, opt.right}},
                    {"pixel_format", opt.pixel_format},
                    {"trigger", opt.trigger},
                    {"gain", opt.gain},
                    {"projector", projector.describe()},
                    {"frames", per_frame}};
    return s;
  }

  // Frame k of the stack: move, trigger, take both, pair; retried up to frame_retries times.
  void frame(int k, Stack& s, nlohmann::json& per_frame, guint64& t0) {
    const int n = int(opt.patterns.size());
    {
      const ProjectorState& ps = opt.patterns[std::size_t(k)];
      MirrorReport rep;
      Frame f[2];
      int tries = 0;
      for (;; ++tries) {
        // Drained before the move: with the line trigger the controller fires as the mirror
        // settles, before its ack. Each try moves again (absolute, so harmless), which in line
        // mode is what triggers the cameras again.
        for (auto& c : cams) {
          if (c.lost) throw HardwareError(c.name + " camera " + c.address + ": control lost (disconnected)");
          c.drain();
        }
        const guint64 not_before = guint64(g_get_real_time()) * 1000;
        const int resends = rep.retries;
        rep = projector.move({ps.tilt_rad, ps.piston_m});
        rep.retries += resends;
        if (opt.settle_s > 0) std::this_thread::sleep_for(std::chrono::duration<double>(opt.settle_s));
        if (opt.trigger == "software") {
          trigger(0);
          trigger(1);
        }
        std::string why[2];
        const bool ok0 = take(0, f[0], why[0], not_before), ok1 = take(1, f[1], why[1], not_before);
        bool ok = ok0 && ok1;
        std::string reason;
        for (int c = 0; c < 2; ++c)
          if (!(c == 0 ? ok0 : ok1)) reason += (reason.empty() ? "" : "; ") + cams[c].name + " camera " + cams[c].address + ": " + why[c];
        if (ok) {
          const double dt = std::abs(double(f[0].host_ns) - double(f[1].host_ns)) * 1e-9;
          if (dt > opt.pair_tolerance_s) {
            ok = false;
            reason = "the pair arrived " + std::to_string(dt * 1e3) + " ms apart (tolerance " + std::to_string(opt.pair_tolerance_s * 1e3) + " ms)";
          } else if (f[0].image.width != f[1].image.width || f[0].image.height != f[1].image.height) {
            throw HardwareError("the cameras deliver different image sizes");
          }
        }
        // A frame id that skips means a frame the camera made and the host never got (the
        // trigger index is then ambiguous): the pair is taken again.
        for (int c = 0; c < 2 && ok; ++c) {
          Camera& cam = cams[c];
          if (cam.have_last && f[c].id != cam.last_id + 1 && !(cam.last_id == 65535 && f[c].id == 1)) {
            ok = false;
            reason = cam.name + " camera " + cam.address + ": frame id " + std::to_string(f[c].id) + " after " + std::to_string(cam.last_id);
          }
        }
        // A camera whose frame did not arrive may have made one (the id is then unknown).
        for (int c = 0; c < 2; ++c) {
          cams[c].have_last = c == 0 ? ok0 : ok1;
          if (cams[c].have_last) cams[c].last_id = f[c].id;
        }
        if (ok) break;
        if (tries >= opt.frame_retries) {
          // A camera that sent nothing is reopened before the next stack.
          for (int c = 0; c < 2; ++c)
            if (why[c].find("no frame") != std::string::npos) need_reopen[c] = true;
          throw HardwareError("frame " + std::to_string(k) + " of " + std::to_string(n) + " failed after " + std::to_string(tries + 1) +
                              " tries (" + reason + "); no stack written");
        }
      }
      if (k == 0) {
        t0 = f[0].device_ns;
        s.meta.width = f[0].image.width;
        s.meta.height = f[0].image.height;
      } else if (!f[0].image.same_size(s.meta.width, s.meta.height)) {
        throw HardwareError("the image size changed within the stack");
      }
      FrameInfo fi;
      fi.index = k;
      fi.timestamp_s = double(f[0].device_ns - t0) * 1e-9;
      fi.exposure_s = opt.exposure_s;
      fi.projector = ps;
      s.meta.frames.push_back(fi);
      per_frame.push_back({{"index", k},
                           {"reported_tilt_rad", rep.tilt_rad},
                           {"reported_piston_m", rep.piston_m},
                           {"settle_s", rep.settle_s},
                           {"projector_retries", rep.retries},
                           {"frame_retries", tries},
                           {"frame_id", {f[0].id, f[1].id}},
                           {"device_timestamp_ns", {f[0].device_ns, f[1].device_ns}},
                           {"host_timestamp_ns", {f[0].host_ns, f[1].host_ns}}});
      s.left.push_back(std::move(f[0].image));
      s.right.push_back(std::move(f[1].image));
    }
  }
};

GenicamSource::GenicamSource(GenicamOptions opt, Projector& projector) {
  check(opt);
  impl_ = std::make_unique<Impl>(std::move(opt), projector);
}

GenicamSource::~GenicamSource() = default;

std::string GenicamSource::describe() const { return "genicam:" + impl_->opt.left + "," + impl_->opt.right; }

std::optional<Stack> GenicamSource::next() { return impl_->capture(); }

#else

bool have_genicam() { return false; }

struct GenicamSource::Impl {};

GenicamSource::GenicamSource(GenicamOptions opt, Projector&) {
  check(opt);
  throw InputError("<options>", "source", "this build has no GenICam support (Aravis, libaravis-dev, was not found at configure time)");
}
GenicamSource::~GenicamSource() = default;
std::string GenicamSource::describe() const { return "genicam (not built)"; }
std::optional<Stack> GenicamSource::next() { return std::nullopt; }

#endif

}  // namespace sltwin::live
