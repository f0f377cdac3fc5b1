// The projector behind one interface: `sim` (the commanded state is the state) and `mems`, a
// MEMS mirror controller spoken to over a line protocol on TCP (docs/hardware.md). An emulator
// of the `mems` protocol serves tests and dry runs (`sltwin mems-emulator`).
#pragma once
#include <atomic>
#include <chrono>
#include <cstdint>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>

namespace sltwin::live {

// A projector or camera that did not do what it was asked (timeouts, lost frames, lost
// connections): exit code 1, never a partial stack.
class HardwareError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct MirrorCommand {
  double tilt_rad = 0, piston_m = 0;
};

// What the projector reports after a move: the measured mirror state once settled.
struct MirrorReport {
  double tilt_rad = 0, piston_m = 0;
  double settle_s = 0;  // time from the command to the settled state
  int retries = 0;      // commands resent before the ack arrived
};

class Projector {
 public:
  virtual ~Projector() = default;
  virtual std::string describe() const = 0;
  virtual void laser(bool on) = 0;
  // Moves the mirror and returns once it has settled.
  virtual MirrorReport move(const MirrorCommand& c) = 0;
};

// The ideal projector: reports exactly what it was commanded, at once.
class SimProjector final : public Projector {
 public:
  std::string describe() const override { return "sim"; }
  void laser(bool) override {}
  MirrorReport move(const MirrorCommand& c) override { return {c.tilt_rad, c.piston_m, 0.0, 0}; }
};

struct MemsOptions {
  double ack_timeout_s = 0.2;  // per try
  int retries = 3;             // resends of one command after a missed ack
  double connect_timeout_s = 2.0;
};

// The `mems` client. Every request carries a sequence number and is answered with the same
// one; an ack that does not come within ack_timeout_s is asked for again (the commands are
// absolute, so a resend is harmless) up to `retries` times; a late ack of an earlier request
// is discarded. A dropped connection is reopened once per command.
class MemsProjector final : public Projector {
 public:
  // host must be an IPv4 address (no name lookup, no broadcast).
  MemsProjector(std::string host, int port, MemsOptions opt = {});
  ~MemsProjector() override;
  MemsProjector(const MemsProjector&) = delete;
  MemsProjector& operator=(const MemsProjector&) = delete;
  std::string describe() const override;
  void laser(bool on) override;
  MirrorReport move(const MirrorCommand& c) override;
  std::string device() const { return device_; }  // from the HELLO reply

 private:
  // Sends "<seq> <body>" and returns the reply's words after "<seq> OK"; throws HardwareError.
  std::string request(const std::string& body, int* retries = nullptr);
  void connect();
  void close_socket();
  bool read_line_until(std::string& line, std::chrono::steady_clock::time_point deadline);
  std::string host_;
  int port_;
  MemsOptions opt_;
  int fd_ = -1;
  std::uint64_t seq_ = 0;
  std::string buffer_, device_;
};

// Parses "mems:HOST:PORT" or "sim"; throws InputError naming `field` otherwise.
std::unique_ptr<Projector> make_projector(const std::string& spec, const std::string& field = "projector");

// The emulator: a `mems` controller on 127.0.0.1 (one client at a time), with a settle time,
// a measured state off the command by seeded jitter, and faults for tests.
struct EmulatorOptions {
  int port = 0;                       // 0: an ephemeral port (see port())
  double settle_s = 0.002;            // the mirror's move and settle (DESIGN.md: 2 ms)
  double tilt_jitter_rad = 5e-6;      // measured tilt off the command, standard deviation
  double piston_jitter_m = 15e-9;     // measured piston off the command
  std::uint64_t seed = 1;
};

class MemsEmulator {
 public:
  explicit MemsEmulator(EmulatorOptions opt = {});
  ~MemsEmulator();
  MemsEmulator(const MemsEmulator&) = delete;
  MemsEmulator& operator=(const MemsEmulator&) = delete;
  int port() const { return port_; }
  // Faults: the next n acks are not sent (the commands still act); the client's connection is
  // closed after the next n requests.
  void drop_acks(int n) { drop_acks_ = n; }
  void close_after(int n) { close_after_ = n; }
  long requests() const { return requests_; }
  bool laser_on() const { return laser_; }

 private:
  void serve();
  std::string handle(const std::string& line);
  EmulatorOptions opt_;
  int listen_fd_ = -1, port_ = 0;
  std::atomic<bool> stop_{false};
  std::atomic<int> drop_acks_{0}, close_after_{-1};
  std::atomic<long> requests_{0};
  std::atomic<bool> laser_{false};
  double tilt_ = 0, piston_ = 0;
  std::uint64_t moves_ = 0;
  std::thread thread_;
};

}  // namespace sltwin::live
