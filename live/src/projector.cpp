#include "sltwin/live/projector.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <sstream>
#include <vector>

#include "sltwin/core/error.h"
#include "sltwin/core/rng.h"

namespace sltwin::live {

namespace {

using Clock = std::chrono::steady_clock;

// The controller answered ERR: final, never resent.
class RefusedError : public HardwareError {
 public:
  using HardwareError::HardwareError;
};

double seconds_between(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double>(b - a).count(); }

bool send_all(int fd, const std::string& s) {
  std::size_t off = 0;
  while (off < s.size()) {
    const ssize_t n = ::send(fd, s.data() + off, s.size() - off, MSG_NOSIGNAL);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    off += std::size_t(n);
  }
  return true;
}

std::vector<std::string> words(const std::string& s) {
  std::istringstream in(s);
  std::vector<std::string> w;
  for (std::string x; in >> x;) w.push_back(x);
  return w;
}

// A finite number, or throws.
double number(const std::string& s) {
  std::size_t used = 0;
  const double v = std::stod(s, &used);
  if (used != s.size() || !std::isfinite(v)) throw std::invalid_argument("not a finite number: " + s);
  return v;
}

sockaddr_in ipv4(const std::string& host, int port, const std::string& what) {
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(std::uint16_t(port));
  if (inet_pton(AF_INET, host.c_str(), &a.sin_addr) != 1)
    throw InputError("<options>", what, "'" + host + "' is not an IPv4 address (names are not looked up)");
  return a;
}

}  // namespace

// --- client ------------------------------------------------------------------------------------

MemsProjector::MemsProjector(std::string host, int port, MemsOptions opt) : host_(std::move(host)), port_(port), opt_(opt) {
  if (port_ < 1 || port_ > 65535) throw InputError("<options>", "projector", "port " + std::to_string(port_) + " is not in 1..65535");
  ipv4(host_, port_, "projector");  // validates the address before any connection
  try {
    connect();
    const std::vector<std::string> w = words(request("HELLO"));
    // "PROTOCOL 1 DEVICE name"
    if (w.size() < 2 || w[0] != "PROTOCOL" || w[1] != "1")
      throw HardwareError(describe() + ": HELLO answered without PROTOCOL 1 (not a mems controller?)");
    if (w.size() >= 4 && w[2] == "DEVICE") device_ = w[3];
  } catch (...) {
    close_socket();  // the destructor does not run for a constructor that throws
    throw;
  }
}

MemsProjector::~MemsProjector() { close_socket(); }

std::string MemsProjector::describe() const { return "mems:" + host_ + ":" + std::to_string(port_); }

void MemsProjector::close_socket() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
  buffer_.clear();
}

void MemsProjector::connect() {
  close_socket();
  const sockaddr_in a = ipv4(host_, port_, "projector");
  fd_ = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd_ < 0) throw HardwareError(describe() + ": socket: " + std::strerror(errno));
  const int one = 1;
  ::setsockopt(fd_, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  const int flags = ::fcntl(fd_, F_GETFL, 0);
  ::fcntl(fd_, F_SETFL, flags | O_NONBLOCK);
  int rc = ::connect(fd_, reinterpret_cast<const sockaddr*>(&a), sizeof a);
  if (rc < 0 && errno == EINPROGRESS) {
    pollfd p{fd_, POLLOUT, 0};
    const auto until = Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(opt_.connect_timeout_s));
    do {
      const int ms = int(std::max(0.0, seconds_between(Clock::now(), until)) * 1000);
      rc = ::poll(&p, 1, ms);
    } while (rc < 0 && errno == EINTR);
    int err = 0;
    socklen_t len = sizeof err;
    if (rc == 1) ::getsockopt(fd_, SOL_SOCKET, SO_ERROR, &err, &len);
    if (rc != 1 || err != 0) {
      const std::string why = rc == 0 ? "timed out" : std::strerror(err ? err : errno);
      close_socket();
      throw HardwareError(describe() + ": connect " + why);
    }
  } else if (rc < 0) {
    const std::string why = std::strerror(errno);
    close_socket();
    throw HardwareError(describe() + ": connect " + why);
  }
  ::fcntl(fd_, F_SETFL, flags & ~O_NONBLOCK);
}

bool MemsProjector::read_line_until(std::string& line, std::chrono::steady_clock::time_point deadline) {
  for (;;) {
    if (const auto nl = buffer_.find('\n'); nl != std::string::npos) {
      line = buffer_.substr(0, nl);
      buffer_.erase(0, nl + 1);
      if (!line.empty() && line.back() == '\r') line.pop_back();
      return true;
    }
    const double left = seconds_between(Clock::now(), deadline);
    if (left <= 0) return false;
    pollfd p{fd_, POLLIN, 0};
    const int rc = ::poll(&p, 1, std::max(1, int(left * 1000)));
    if (rc == 0) return false;
    if (rc < 0) {
      if (errno == EINTR) continue;
      throw HardwareError(describe() + ": poll: " + std::strerror(errno));
    }
    char buf[512];
    const ssize_t n = ::recv(fd_, buf, sizeof buf, 0);
    if (n == 0) throw HardwareError(describe() + ": connection closed by the controller");
    if (n < 0) {
      if (errno == EINTR) continue;
      throw HardwareError(describe() + ": recv: " + std::strerror(errno));
    }
    buffer_.append(buf, std::size_t(n));
    if (buffer_.size() > 65536) throw HardwareError(describe() + ": reply line longer than 64 KiB");
  }
}

std::string MemsProjector::request(const std::string& body, int* retries) {
  const std::uint64_t seq = ++seq_;
  const std::string tag = std::to_string(seq);
  bool reconnected = false;
  for (int attempt = 0; attempt <= opt_.retries;) {
    try {
      if (fd_ < 0) connect();
      if (!send_all(fd_, tag + " " + body + "\n")) throw HardwareError(describe() + ": send failed");
      // One deadline per try: replies to earlier requests do not extend it.
      const auto deadline = Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(opt_.ack_timeout_s));
      std::string line;
      while (read_line_until(line, deadline)) {
        const std::vector<std::string> w = words(line);
        if (w.size() < 2 || w[0] != tag) continue;  // a late ack of an earlier request
        if (w[1] == "ERR") throw RefusedError(describe() + ": " + body + " refused:" + line.substr(line.find("ERR") + 3));
        if (w[1] != "OK") throw RefusedError(describe() + ": malformed reply '" + line + "' to " + body);
        if (retries) *retries = attempt;
        const std::size_t at = line.find("OK") + 2;
        return at < line.size() ? line.substr(at + 1) : std::string();
      }
      ++attempt;  // no ack in time: the same request again
    } catch (const RefusedError&) {
      throw;
    } catch (const HardwareError& e) {
      // A lost connection is reopened once per command, without counting as a resend.
      if (reconnected) throw HardwareError(describe() + ": connection lost again after reconnecting (" + e.what() + ")");
      reconnected = true;
      close_socket();
    }
  }
  throw HardwareError(describe() + ": no ack for '" + body + "' after " + std::to_string(opt_.retries + 1) + " tries of " +
                      std::to_string(int(opt_.ack_timeout_s * 1000)) + " ms");
}

void MemsProjector::laser(bool on) {
  const std::vector<std::string> w = words(request(on ? "LASER ON" : "LASER OFF"));
  if (w.size() != 2 || w[0] != "LASER" || w[1] != (on ? "ON" : "OFF"))
    throw HardwareError(describe() + ": LASER reply does not confirm the state");
}

MirrorReport MemsProjector::move(const MirrorCommand& c) {
  char body[96];
  std::snprintf(body, sizeof body, "SET %.6f %.4f", c.tilt_rad * 1e6, c.piston_m * 1e9);
  MirrorReport r;
  const std::vector<std::string> w = words(request(body, &r.retries));
  // "TILT urad PISTON nm SETTLE_US us"
  try {
    if (w.size() != 6 || w[0] != "TILT" || w[2] != "PISTON" || w[4] != "SETTLE_US") throw std::invalid_argument("fields");
    r.tilt_rad = number(w[1]) * 1e-6;
    r.piston_m = number(w[3]) * 1e-9;
    r.settle_s = number(w[5]) * 1e-6;
  } catch (const std::exception&) {
    throw HardwareError(describe() + ": SET reply is not 'TILT <urad> PISTON <nm> SETTLE_US <us>'");
  }
  return r;
}

std::unique_ptr<Projector> make_projector(const std::string& spec, const std::string& field) {
  if (spec == "sim") return std::make_unique<SimProjector>();
  if (spec.rfind("mems:", 0) == 0) {
    const std::string rest = spec.substr(5);
    const std::size_t colon = rest.rfind(':');
    if (colon == std::string::npos) throw InputError("<options>", field, "expected mems:HOST:PORT, got '" + spec + "'");
    int port = 0;
    try {
      std::size_t used = 0;
      port = std::stoi(rest.substr(colon + 1), &used);
      if (used != rest.size() - colon - 1) throw std::invalid_argument("port");
    } catch (const std::exception&) {
      throw InputError("<options>", field, "port of '" + spec + "' is not a number");
    }
    return std::make_unique<MemsProjector>(rest.substr(0, colon), port);
  }
  throw InputError("<options>", field, "'" + spec + "' is neither sim nor mems:HOST:PORT");
}

// --- emulator ----------------------------------------------------------------------------------

MemsEmulator::MemsEmulator(EmulatorOptions opt) : opt_(opt) {
  listen_fd_ = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (listen_fd_ < 0) throw HardwareError(std::string("mems emulator: socket: ") + std::strerror(errno));
  const int one = 1;
  ::setsockopt(listen_fd_, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  const sockaddr_in a = ipv4("127.0.0.1", opt_.port, "port");
  if (::bind(listen_fd_, reinterpret_cast<const sockaddr*>(&a), sizeof a) < 0 || ::listen(listen_fd_, 4) < 0) {
    const std::string why = std::strerror(errno);
    ::close(listen_fd_);
    throw HardwareError("mems emulator: cannot listen on 127.0.0.1:" + std::to_string(opt_.port) + ": " + why);
  }
  sockaddr_in b{};
  socklen_t len = sizeof b;
  ::getsockname(listen_fd_, reinterpret_cast<sockaddr*>(&b), &len);
  port_ = ntohs(b.sin_port);
  thread_ = std::thread([this] { serve(); });
}

MemsEmulator::~MemsEmulator() {
  stop_ = true;
  ::shutdown(listen_fd_, SHUT_RDWR);
  if (thread_.joinable()) thread_.join();
  ::close(listen_fd_);
}

std::string MemsEmulator::handle(const std::string& line) {
  const std::vector<std::string> w = words(line);
  if (w.empty()) return "";
  const std::string& seq = w[0];
  auto err = [&](const std::string& m) { return seq + " ERR " + m; };
  if (w.size() < 2) return err("empty request");
  const std::string& cmd = w[1];
  char buf[160];
  if (cmd == "HELLO") return seq + " OK PROTOCOL 1 DEVICE sltwin-mems-emulator";
  if (cmd == "LASER") {
    if (w.size() != 3 || (w[2] != "ON" && w[2] != "OFF")) return err("LASER ON|OFF");
    laser_ = w[2] == "ON";
    return seq + " OK LASER " + w[2];
  }
  if (cmd == "STATE") {
    std::snprintf(buf, sizeof buf, " OK TILT %.6f PISTON %.4f LASER %s", tilt_ * 1e6, piston_ * 1e9, laser_ ? "ON" : "OFF");
    return seq + buf;
  }
  if (cmd == "SET") {
    double t = 0, p = 0;
    try {
      if (w.size() != 4) throw std::invalid_argument("args");
      t = number(w[2]) * 1e-6;
      p = number(w[3]) * 1e-9;
    } catch (const std::exception&) {
      return err("SET <tilt_urad> <piston_nm>");
    }
    if (std::abs(t) > 6.0e-3 * (1 + 1e-9)) return err("tilt beyond the mirror's +-6 mrad range");
    // The mirror moves and settles; the measured state is off the command by the controller's
    // jitter, drawn per move from the emulator's seed.
    std::this_thread::sleep_for(std::chrono::duration<double>(opt_.settle_s));
    Rng rng(hash_coords({opt_.seed, 0x454d55ull, moves_++}));  // "EMU"
    tilt_ = t + opt_.tilt_jitter_rad * rng.normal();
    piston_ = p + opt_.piston_jitter_m * rng.normal();
    std::snprintf(buf, sizeof buf, " OK TILT %.6f PISTON %.4f SETTLE_US %.0f", tilt_ * 1e6, piston_ * 1e9, opt_.settle_s * 1e6);
    return seq + buf;
  }
  return err("unknown command " + cmd);
}

void MemsEmulator::serve() {
  while (!stop_) {
    pollfd p{listen_fd_, POLLIN, 0};
    if (::poll(&p, 1, 50) <= 0) continue;
    const int fd = ::accept4(listen_fd_, nullptr, nullptr, SOCK_CLOEXEC);
    if (fd < 0) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));  // EMFILE and the like: no busy loop
      continue;
    }
    // A client that stops reading cannot block the emulator (or its destructor) forever.
    const timeval tv{0, 200000};
    ::setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
    std::string buffer;
    bool open = true;
    while (open && !stop_) {
      pollfd q{fd, POLLIN, 0};
      if (::poll(&q, 1, 50) <= 0) continue;
      char buf[512];
      const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
      if (n <= 0) break;
      buffer.append(buf, std::size_t(n));
      if (buffer.size() > 65536) break;  // no line is this long: drop the client
      for (std::size_t nl; open && (nl = buffer.find('\n')) != std::string::npos;) {
        std::string line = buffer.substr(0, nl);
        buffer.erase(0, nl + 1);
        if (!line.empty() && line.back() == '\r') line.pop_back();
        ++requests_;
        const std::string reply = handle(line);
        int d = drop_acks_.load();
        while (d > 0 && !drop_acks_.compare_exchange_weak(d, d - 1)) {
        }
        if (d <= 0 && !reply.empty()) send_all(fd, reply + "\n");
        int c = close_after_.load();
        while (c > 0 && !close_after_.compare_exchange_weak(c, c == 1 ? -1 : c - 1)) {
        }
        if (c == 1) open = false;
      }
    }
    ::close(fd);
  }
}

}  // namespace sltwin::live
