// The hardware path on loopback: the mems protocol against its emulator, replay through
// `sltwin live`, and, where Aravis is built in, two GigE Vision fake cameras (127.0.0.1 and
// 127.0.0.2) acquired through the real GigE Vision stack. The cameras run inside a network
// namespace this process creates for itself (nothing is ever broadcast outside it).
#define CATCH_CONFIG_RUNNER
#include <catch2/catch.hpp>

#include <net/if.h>
#include <netinet/in.h>
#include <arpa/inet.h>
#include <sched.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <functional>
#include <optional>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include <nlohmann/json.hpp>

#include "sltwin/calib/rig.h"
#include "sltwin/core/error.h"
#include "sltwin/core/stack.h"
#include "sltwin/live/frame_source.h"
#include "sltwin/live/genicam.h"
#include "sltwin/live/projector.h"
#include "support/cli_run.h"

#ifdef SLTWIN_HAVE_ARAVIS
#include <arv.h>
#endif

namespace fs = std::filesystem;
using namespace sltwin;
using namespace sltwin::live;

namespace {

bool g_netns = false;  // inside our own network namespace with 127.0.0.1 and 127.0.0.2 up
const fs::path kTmp = fs::path(SLTWIN_TEST_TMP) / "live";

// A fresh network namespace whose loopback is up and also carries 127.0.0.2 (alias lo:1).
// Needs CAP_SYS_ADMIN and CAP_NET_ADMIN (root); runs before any thread exists, so every thread
// the tests start lives in it.
bool enter_private_netns() {
  if (::unshare(CLONE_NEWNET) != 0) return false;
  const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
  if (fd < 0) return false;
  ifreq ifr{};
  std::strncpy(ifr.ifr_name, "lo", IFNAMSIZ - 1);
  bool ok = ::ioctl(fd, SIOCGIFFLAGS, &ifr) == 0;
  ifr.ifr_flags |= IFF_UP;
  ok = ok && ::ioctl(fd, SIOCSIFFLAGS, &ifr) == 0;
  ifreq alias{};
  std::strncpy(alias.ifr_name, "lo:1", IFNAMSIZ - 1);
  auto* sin = reinterpret_cast<sockaddr_in*>(&alias.ifr_addr);
  sin->sin_family = AF_INET;
  ::inet_pton(AF_INET, "127.0.0.2", &sin->sin_addr);
  ok = ok && ::ioctl(fd, SIOCSIFADDR, &alias) == 0;
  ::close(fd);
  return ok;
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace

int main(int argc, char** argv) {
  g_netns = enter_private_netns();
  if (!g_netns) std::fprintf(stderr, "test_live: no private network namespace (needs root): the GenICam cases are skipped\n");
  return Catch::Session().run(argc, argv);
}

TEST_CASE("mems protocol: moves report the measured state, acks lost or late are recovered, refusals are final") {
  EmulatorOptions eo;
  eo.settle_s = 0.001;
  MemsEmulator emu(eo);
  MemsOptions mo;
  // Long enough that a loaded machine (the test suite runs in parallel) answers a resent
  // command within it: with 0.05 s the retry itself timed out now and then.
  mo.ack_timeout_s = 0.5;
  mo.retries = 2;
  MemsProjector p("127.0.0.1", emu.port(), mo);
  CHECK(p.device() == "sltwin-mems-emulator");
  p.laser(true);
  CHECK(emu.laser_on());
  const MirrorReport r = p.move({3e-3, 120e-9});
  // The measured state is the command plus the controller's jitter (5 urad, 15 nm sigma).
  CHECK(std::abs(r.tilt_rad - 3e-3) < 5 * eo.tilt_jitter_rad);
  CHECK(std::abs(r.piston_m - 120e-9) < 5 * eo.piston_jitter_m);
  CHECK(r.tilt_rad != 3e-3);
  CHECK(r.settle_s == Approx(eo.settle_s));
  CHECK(r.retries == 0);
  // One dropped ack: the command is sent again and acknowledged.
  emu.drop_acks(1);
  const MirrorReport r2 = p.move({1e-3, 0});
  CHECK(r2.retries == 1);
  CHECK(std::abs(r2.tilt_rad - 1e-3) < 5 * eo.tilt_jitter_rad);
  // More drops than retries: a clear error.
  emu.drop_acks(10);
  try {
    p.move({2e-3, 0});
    FAIL("no error after the acks were dropped");
  } catch (const HardwareError& e) {
    CHECK(std::string(e.what()).find("no ack") != std::string::npos);
  }
  emu.drop_acks(0);
  // The controller closes the connection: the client reconnects and the move goes through.
  emu.close_after(1);
  p.move({1e-3, 0});
  CHECK_NOTHROW(p.move({1.5e-3, 10e-9}));
  // A refusal (beyond the mirror's range) is not retried.
  const long before = emu.requests();
  try {
    p.move({9e-3, 0});
    FAIL("no error for a tilt beyond range");
  } catch (const HardwareError& e) {
    CHECK(std::string(e.what()).find("refused") != std::string::npos);
  }
  CHECK(emu.requests() == before + 1);
  // Nobody listening: a clear error, not a hang (a port just freed by the system).
  int dead_port = 0;
  {
    const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    ::inet_pton(AF_INET, "127.0.0.1", &a.sin_addr);
    REQUIRE(::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0);
    socklen_t len = sizeof a;
    ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
    dead_port = ntohs(a.sin_port);
    ::close(fd);
  }
  CHECK_THROWS_AS(MemsProjector("127.0.0.1", dead_port, mo), HardwareError);
  CHECK_THROWS_AS(make_projector("mems:localhost:5000"), InputError);  // names are never looked up
  CHECK_THROWS_AS(make_projector("mems:127.0.0.1"), InputError);
  CHECK_THROWS_AS(make_projector("laser"), InputError);
}

TEST_CASE("replay through sltwin live gives byte-identical reconstructions to sltwin reconstruct") {
  fs::create_directories(kTmp);
  const fs::path stack = kTmp / "replay_stack", rec = kTmp / "replay_recon", live_out = kTmp / "replay_live";
  fs::remove_all(stack);
  fs::remove_all(rec);
  fs::remove_all(live_out);
  const std::string scene = std::string(SLTWIN_DATA_DIR) + "/scenes/plane_600mm.yaml";
  REQUIRE(test::run_sltwin(kTmp, "render " + scene + " --out " + stack.string()).code == 0);
  REQUIRE(test::run_sltwin(kTmp, "reconstruct " + stack.string() + " --out " + rec.string()).code == 0);
  const test::Run r = test::run_sltwin(kTmp, "live --source replay:" + stack.string() + " --every 1 --out " + live_out.string());
  INFO(r.err);
  REQUIRE(r.code == 0);
  CHECK(r.err.find("stack 0: capture") != std::string::npos);  // per-stage latency
  std::size_t files = 0;
  for (const auto& e : fs::directory_iterator(rec)) {
    INFO(e.path().filename());
    REQUIRE(fs::exists(live_out / "000000" / e.path().filename()));
    // Every file byte for byte, except the stage timings, which no two runs share.
    if (e.path().filename() != "timings.json") CHECK(slurp(e.path()) == slurp(live_out / "000000" / e.path().filename()));
    ++files;
  }
  CHECK(files >= 7);
  CHECK(fs::exists(rec / "recon.json"));
  CHECK(fs::exists(live_out / "000000" / "timings.json"));
  // A folder of image pairs replays too (bit depth from the PNGs); inconsistent ones are refused.
  const Stack s = read_stack(stack);
  const fs::path pairs = kTmp / "pairs";
  fs::remove_all(pairs);
  fs::create_directories(pairs / "left");
  fs::create_directories(pairs / "right");
  for (int i = 0; i < 3; ++i) {
    fs::copy_file(stack / "left" / frame_name(i), pairs / "left" / frame_name(i));
    fs::copy_file(stack / "right" / frame_name(i), pairs / "right" / frame_name(i));
  }
  const Stack p = read_image_pairs(pairs);
  CHECK(p.frame_count() == 3);
  CHECK(p.meta.bit_depth == 16);
  CHECK(p.left[2].data == s.left[2].data);
  fs::remove(pairs / "right" / frame_name(2));
  CHECK_THROWS_AS(read_image_pairs(pairs), InputError);
  // Bad specs exit 2 naming the option.
  const test::Run bad = test::run_sltwin(kTmp, "live --source tape:" + stack.string());
  CHECK(bad.code == 2);
  CHECK(bad.err.find("source") != std::string::npos);
  const test::Run bad2 = test::run_sltwin(kTmp, "capture --source genicam:127.0.0.1 --out " + (kTmp / "x").string());
  CHECK(bad2.code == 2);
  CHECK(!fs::exists(kTmp / "x"));
}

#ifdef SLTWIN_HAVE_ARAVIS
namespace {

// Two fake GigE Vision cameras that send the frames of a given stack (frame k at its k-th
// trigger), or Aravis's own ramp when none is given.
struct FakePair {
  struct Cam {
    ArvGvFakeCamera* fake = nullptr;
    const std::vector<ImageU16>* frames = nullptr;
    std::atomic<int> sent{0};
  };
  Cam cams[2];
  static void fill(ArvBuffer* b, void* data, guint32, guint32, ArvPixelFormat pf) {
    auto* c = static_cast<Cam*>(data);
    const int k = c->sent++;
    size_t size = 0;
    auto* out = static_cast<unsigned char*>(const_cast<void*>(arv_buffer_get_data(b, &size)));
    const ImageU16& img = (*c->frames)[std::size_t(k) % c->frames->size()];
    const bool wide = pf == ARV_PIXEL_FORMAT_MONO_16;
    for (std::size_t i = 0; i < img.data.size(); ++i) {
      if (wide) {
        out[2 * i] = static_cast<unsigned char>(img.data[i] & 0xff);
        out[2 * i + 1] = static_cast<unsigned char>(img.data[i] >> 8);
      } else {
        out[i] = static_cast<unsigned char>(img.data[i] >> 8);
      }
    }
  }
  void start(int c, const std::vector<ImageU16>* frames) {
    static const char* addr[2] = {"127.0.0.1", "127.0.0.2"};
    static const char* serial[2] = {"FAKE-L", "FAKE-R"};
    cams[c].fake = arv_gv_fake_camera_new(addr[c], serial[c]);
    REQUIRE(cams[c].fake);
    REQUIRE(arv_gv_fake_camera_is_running(cams[c].fake));
    ArvFakeCamera* fc = arv_gv_fake_camera_get_fake_camera(cams[c].fake);
    arv_fake_camera_set_trigger_frequency(fc, 1000.0);  // the trigger register is polled: 1 ms
    cams[c].frames = frames;
    cams[c].sent = 0;
    if (frames) arv_fake_camera_set_fill_pattern(fc, &FakePair::fill, &cams[c]);
  }
  void stop(int c) {
    if (cams[c].fake) g_object_unref(cams[c].fake);
    cams[c].fake = nullptr;
  }
  ~FakePair() {
    stop(0);
    stop(1);
  }
};

GenicamOptions fake_options(const calib::RigDefinition& rig) {
  GenicamOptions g;
  g.left = "127.0.0.1";
  g.right = "127.0.0.2";
  g.width = rig.left.width;
  g.height = rig.left.height;
  g.frame_timeout_s = 1.0;
  g.pair_tolerance_s = 0.05;
  g.settle_s = 0;
  for (const auto& p : rig.projector.patterns) {
    ProjectorState s;
    s.tilt_rad = p.tilt_rad;
    s.piston_m = rig.projector.piston_for_phase(p.phase_rad);
    s.phase_rad = p.phase_rad;
    s.frequency_cycles_per_rad = rig.projector.frequency_cycles_per_rad(p.tilt_rad);
    g.patterns.push_back(s);
  }
  return g;
}

// A projector whose k-th move runs a hook first (to inject a fault mid-stack).
// Runs a hook before the move with index `at` (counting every move, retries included), or before
// the first move to the command `when` (whatever retries came before it).
class HookedProjector final : public Projector {
 public:
  HookedProjector(Projector& inner, int at, std::function<void()> hook) : inner_(inner), at_(at), hook_(std::move(hook)) {}
  HookedProjector(Projector& inner, MirrorCommand when, std::function<void()> hook)
      : inner_(inner), when_(when), hook_(std::move(hook)) {}
  std::string describe() const override { return inner_.describe(); }
  void laser(bool on) override { inner_.laser(on); }
  MirrorReport move(const MirrorCommand& c) override {
    const bool now = when_ ? c.tilt_rad == when_->tilt_rad && c.piston_m == when_->piston_m : moves_ == at_;
    ++moves_;
    if (now && hook_) {
      hook_();
      hook_ = nullptr;
    }
    return inner_.move(c);
  }

 private:
  Projector& inner_;
  int at_ = -1, moves_ = 0;
  std::optional<MirrorCommand> when_;
  std::function<void()> hook_;
};

}  // namespace

TEST_CASE("genicam: a 15-pair stack through GigE Vision fake cameras and the mems emulator, written and read back") {
  if (!g_netns) {
    WARN("skipped: no private network namespace");
    return;
  }
  fs::create_directories(kTmp);
  const calib::RigDefinition rig = calib::load_rig(std::string(SLTWIN_DATA_DIR) + "/calib/prototype.yaml");
  const fs::path src_stack = kTmp / "genicam_src";
  fs::remove_all(src_stack);
  REQUIRE(test::run_sltwin(kTmp, "render " + std::string(SLTWIN_DATA_DIR) + "/scenes/plane_600mm.yaml --out " + src_stack.string()).code == 0);
  const Stack rendered = read_stack(src_stack);
  const int n = int(rig.projector.patterns.size());
  REQUIRE(rendered.frame_count() == n);
  FakePair pair;
  pair.start(0, &rendered.left);
  pair.start(1, &rendered.right);
  MemsEmulator emu;
  MemsProjector mems("127.0.0.1", emu.port());
  GenicamOptions g = fake_options(rig);
  // Frame k of each camera is the rendered frame of its index on that camera. A frame taken
  // again (a late pair on a loaded machine, a reopened camera's first frames) makes the fakes
  // send their next image: frame k then carries rendered frame k + the retries before it.
  auto check_frames = [&](const Stack& st) {
    int shift = 0;
    for (int k = 0; k < n; ++k) {
      shift += st.meta.extra["frames"][std::size_t(k)]["frame_retries"].get<int>();
      INFO("frame " << k << ", retries so far " << shift);
      CHECK(st.left[std::size_t(k)].data == rendered.left[std::size_t((k + shift) % n)].data);
      CHECK(st.right[std::size_t(k)].data == rendered.right[std::size_t((k + shift) % n)].data);
    }
  };

  SECTION("Mono16: every frame arrives, in order, paired, with its metadata; the stack reconstructs") {
    GenicamSource src(g, mems);
    const auto t0 = std::chrono::steady_clock::now();
    const std::optional<Stack> s = src.next();
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    REQUIRE(s);
    CHECK(seconds < 30);
    CHECK(s->frame_count() == n);
    CHECK(s->meta.bit_depth == 16);
    CHECK(s->meta.source == "live");
    CHECK(s->meta.camera_serials == std::vector<std::string>{"FAKE-L", "FAKE-R"});
    // Pairing by trigger index: frame k of each camera is the rendered frame k, left is left.
    check_frames(*s);
    for (int k = 0; k < n; ++k) {
      INFO("frame " << k);
      CHECK(s->meta.frames[std::size_t(k)].projector.tilt_rad == g.patterns[std::size_t(k)].tilt_rad);
      const auto& fx = s->meta.extra["frames"][std::size_t(k)];
      // Reported mirror state: the emulator's measured one, near the command.
      CHECK(std::abs(fx["reported_tilt_rad"].get<double>() - g.patterns[std::size_t(k)].tilt_rad) < 3e-5);
      if (k > 0) {
        CHECK(s->meta.frames[std::size_t(k)].timestamp_s > s->meta.frames[std::size_t(k - 1)].timestamp_s);
        const auto& prev = s->meta.extra["frames"][std::size_t(k - 1)];
        // Consecutive block ids (1..65535, wrapping to 1), except where the pair was taken
        // again: each retry may have advanced a camera by one more frame.
        const std::uint64_t retries = fx["frame_retries"].get<std::uint64_t>();
        for (int c = 0; c < 2; ++c) {
          const std::uint64_t step =
              (fx["frame_id"][c].get<std::uint64_t>() + 65535 - prev["frame_id"][c].get<std::uint64_t>() % 65535) % 65535;
          INFO("camera " << c << ": id step " << step << ", retries " << retries);
          CHECK(step >= 1);
          CHECK(step <= 1 + retries);
        }
      }
    }
    // Written as the renderer writes one, read back, reconstructed by the CLI.
    const fs::path out = kTmp / "genicam_stack";
    fs::remove_all(out);
    const calib::StereoCalibration cal = calib::read_calibration(src_stack / "calib.yaml");
    write_stack_dir(out, *s, &cal);
    const Stack back = read_stack(out);
    CHECK(back.frame_count() == n);
    CHECK(back.meta.camera_serials == s->meta.camera_serials);
    CHECK(back.meta.extra["frames"].size() == std::size_t(n));
    const fs::path rec = kTmp / "genicam_recon";
    fs::remove_all(rec);
    const test::Run rr = test::run_sltwin(kTmp, "reconstruct " + out.string() + " --out " + rec.string());
    INFO(rr.err);
    CHECK(rr.code == 0);
    CHECK(fs::exists(rec / "cloud.ply"));
  }

  SECTION("sltwin capture and sltwin live against the fake cameras and the emulator") {
    MemsEmulator emu2;  // the controller serves one client at a time, and `mems` holds the first
    const std::string src = " --source genicam:127.0.0.1,127.0.0.2 --projector mems:127.0.0.1:" + std::to_string(emu2.port()) +
                            " --pair-tolerance-ms 50 --frame-retries 2";
    const fs::path out = kTmp / "cli_capture";
    fs::remove_all(out);
    const test::Run c = test::run_sltwin(kTmp, "capture" + src + " --out " + out.string() + " --calib " + (src_stack / "calib.yaml").string());
    INFO(c.err);
    REQUIRE(c.code == 0);
    const Stack back = read_stack(out);
    CHECK(back.frame_count() == n);
    CHECK(back.meta.source == "live");
    CHECK(fs::exists(out / "calib.yaml"));
    CHECK(back.meta.extra["projector"] == "mems:127.0.0.1:" + std::to_string(emu2.port()));
    const fs::path lo = kTmp / "cli_live";
    fs::remove_all(lo);
    const test::Run l = test::run_sltwin(kTmp, "live" + src + " --calib " + (src_stack / "calib.yaml").string() + " --count 2 --every 1 --out " + lo.string());
    INFO(l.err);
    REQUIRE(l.code == 0);
    CHECK(fs::exists(lo / "000000" / "cloud.ply"));
    CHECK(fs::exists(lo / "000001" / "cloud.ply"));
    CHECK(l.err.find("stack 1: capture") != std::string::npos);
    // Without a calibration live refuses to start (exit 2), before touching the cameras.
    const test::Run nc = test::run_sltwin(kTmp, "live" + src + " --count 1");
    CHECK(nc.code == 2);
    CHECK(nc.err.find("calib") != std::string::npos);
  }

  SECTION("Mono8: 8-bit frames") {
    g.pixel_format = "Mono8";
    GenicamSource src(g, mems);
    const std::optional<Stack> s = src.next();
    REQUIRE(s);
    CHECK(s->meta.bit_depth == 8);
    int shift = 0;
    for (int k = 0; k <= 3; ++k) shift += s->meta.extra["frames"][std::size_t(k)]["frame_retries"].get<int>();
    CHECK(s->left[3](10, 10) == rendered.left[std::size_t((3 + shift) % n)](10, 10) >> 8);
  }

  SECTION("the emulator drops an ack: the command is resent and the stack completes") {
    HookedProjector hooked(mems, 3, [&] { emu.drop_acks(1); });  // the ack of the 4th move
    GenicamSource src(g, hooked);
    const std::optional<Stack> s = src.next();
    REQUIRE(s);
    int retries = 0;
    for (const auto& fx : s->meta.extra["frames"]) retries += fx["projector_retries"].get<int>();
    CHECK(retries == 1);
  }

  SECTION("packet loss on a camera: a clear error and no stack; the next stack after it clears is whole") {
    g.frame_retries = 1;
    g.frame_timeout_s = 0.3;
    GenicamSource src(g, mems);
    g_object_set(pair.cams[1].fake, "gvsp-lost-ratio", 1.0, nullptr);
    try {
      src.next();
      FAIL("a stack came back with every packet of the right camera lost");
    } catch (const HardwareError& e) {
      const std::string m = e.what();
      CHECK(m.find("right camera 127.0.0.2") != std::string::npos);
      CHECK(m.find("no stack written") != std::string::npos);
    }
    g_object_set(pair.cams[1].fake, "gvsp-lost-ratio", 0.0, nullptr);
    pair.cams[0].sent = 0;
    pair.cams[1].sent = 0;
    const std::optional<Stack> s = src.next();
    REQUIRE(s);
    CHECK(s->frame_count() == n);
  }

  SECTION("a camera stops streaming mid-stack: a clear error and nothing written; it comes back and the source reconnects") {
    g.frame_retries = 1;
    g.frame_timeout_s = 0.5;
    // On frame 5's own command: a retried frame before it (on a loaded machine) must not move the
    // stop to an earlier frame.
    for (int k = 0; k < 5; ++k)
      REQUIRE((g.patterns[std::size_t(k)].tilt_rad != g.patterns[5].tilt_rad ||
               g.patterns[std::size_t(k)].piston_m != g.patterns[5].piston_m));
    HookedProjector hooked(mems, MirrorCommand{g.patterns[5].tilt_rad, g.patterns[5].piston_m}, [&] { pair.stop(1); });
    GenicamSource src2(g, hooked);
    const fs::path out = kTmp / "genicam_cut";
    fs::remove_all(out);
    try {
      const std::optional<Stack> s = src2.next();
      write_stack_dir(out, *s);
      FAIL("a stack came back although the right camera stopped at frame 5");
    } catch (const HardwareError& e) {
      INFO(e.what());
      CHECK(std::string(e.what()).find("frame 5 of 15") != std::string::npos);
      CHECK(std::string(e.what()).find("right camera 127.0.0.2") != std::string::npos);
    }
    CHECK(!fs::exists(out));
    pair.start(1, &rendered.right);
    pair.cams[0].sent = 0;
    const std::optional<Stack> s = src2.next();  // reopens the right camera
    REQUIRE(s);
    CHECK(s->frame_count() == n);
    check_frames(*s);
  }
}
#endif
