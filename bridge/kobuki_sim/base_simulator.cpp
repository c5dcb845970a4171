#include "bridge/kobuki_sim/base_simulator.hpp"

#include <fcntl.h>
#include <poll.h>
#include <sys/epoll.h>
#include <sys/stat.h>
#include <termios.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <climits>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <sstream>
#include <stdexcept>
#include <vector>

#include <spdlog/spdlog.h>

namespace ncs::kobuki {

using Clock = std::chrono::steady_clock;

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr std::uint8_t kUnknownId = 0x42;  // not a Kobuki feedback id: readers must skip it

std::runtime_error sys_error(const std::string& what, const std::string& path, int e) {
  return std::runtime_error("kobuki-sim: " + what + " " + path + ": " + std::strerror(e));
}

std::int64_t mono_ns() {
  timespec ts{};
  ::clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}

std::int8_t pwm_of(double v, double vmax) {
  const double p = std::round(v / vmax * 100.0);
  return static_cast<std::int8_t>(std::clamp(p, -127.0, 127.0));
}

bool parse_u64(const std::string& s, std::uint64_t& out) {
  if (s.empty() || s[0] == '-') return false;
  char* end = nullptr;
  errno = 0;
  const unsigned long long v = std::strtoull(s.c_str(), &end, 10);
  if (errno != 0 || end == s.c_str() || *end != '\0') return false;
  out = v;
  return true;
}

bool parse_seconds(const std::string& s, double& out) {
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(s.c_str(), &end);
  if (errno != 0 || end == s.c_str() || *end != '\0' || !(v >= 0.0) || v > 86400.0) return false;
  out = v;
  return true;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// DriveModel
// ---------------------------------------------------------------------------------------------

void DriveConfig::validate() const {
  auto bad = [](const std::string& field, const std::string& expect, double got) {
    throw std::invalid_argument("kobuki-sim drive." + field + ": expected " + expect + ", got " + std::to_string(got));
  };
  if (!(wheelbase > 0.0) || std::isinf(wheelbase)) bad("wheelbase", "> 0 m", wheelbase);
  if (!(ticks_per_metre > 0.0) || std::isinf(ticks_per_metre)) bad("ticks_per_metre", "> 0", ticks_per_metre);
  if (!(max_speed > 0.0) || std::isinf(max_speed)) bad("max_speed", "> 0 m/s", max_speed);
  if (!(accel >= 0.0) || std::isinf(accel)) bad("accel", ">= 0 m/s^2 (0 = unlimited)", accel);
  if (!(tau >= 0.0) || std::isinf(tau)) bad("tau", ">= 0 s (0 = no lag)", tau);
}

DriveModel::DriveModel(const DriveConfig& cfg) : cfg_(cfg) {
  cfg_.validate();
  off_l_ = cfg.initial_left;
  off_r_ = cfg.initial_right;
}

void DriveModel::set_command(const BaseControl& c) {
  const WheelSpeeds w = wheel_speeds(c, cfg_.wheelbase);
  set_target(w.left, w.right);
}

void DriveModel::set_target(double left, double right) {
  if (!std::isfinite(left) || !std::isfinite(right)) left = right = 0.0;
  const double m = std::max(std::abs(left), std::abs(right));
  if (m > cfg_.max_speed) {  // scale the pair: keeps the commanded arc
    left *= cfg_.max_speed / m;
    right *= cfg_.max_speed / m;
  }
  tl_ = left;
  tr_ = right;
}

void DriveModel::step(double dt) {
  if (!(dt > 0.0)) return;
  const int n = std::max(1, static_cast<int>(std::ceil(dt / 0.001)));
  const double h = dt / n;
  const double a = cfg_.tau > 0.0 ? 1.0 - std::exp(-h / cfg_.tau) : 1.0;
  const double dmax = cfg_.accel * h;
  for (int i = 0; i < n; ++i) {
    if (cfg_.accel > 0.0) {
      rl_ += std::clamp(tl_ - rl_, -dmax, dmax);
      rr_ += std::clamp(tr_ - rr_, -dmax, dmax);
    } else {
      rl_ = tl_;
      rr_ = tr_;
    }
    const double nl = vl_ + (rl_ - vl_) * a;
    const double nr = vr_ + (rr_ - vr_) * a;
    // Trapezoid for a lagging motor; an ideal one (tau = 0) moves at the new speed at once.
    const double ml = cfg_.tau > 0.0 ? 0.5 * (vl_ + nl) : nl;
    const double mr = cfg_.tau > 0.0 ? 0.5 * (vr_ + nr) : nr;
    sl_ += ml * h;
    sr_ += mr * h;
    heading_ += (mr - ml) / cfg_.wheelbase * h;
    vl_ = nl;
    vr_ = nr;
  }
}

std::uint16_t DriveModel::left_encoder() const {
  const auto t = static_cast<std::int64_t>(std::floor(sl_ * cfg_.ticks_per_metre)) + off_l_;
  return static_cast<std::uint16_t>(static_cast<std::uint64_t>(t) & 0xFFFF);
}

std::uint16_t DriveModel::right_encoder() const {
  const auto t = static_cast<std::int64_t>(std::floor(sr_ * cfg_.ticks_per_metre)) + off_r_;
  return static_cast<std::uint16_t>(static_cast<std::uint64_t>(t) & 0xFFFF);
}

void DriveModel::set_encoders(std::uint16_t left, std::uint16_t right) {
  off_l_ = static_cast<std::int64_t>(left) - static_cast<std::int64_t>(std::floor(sl_ * cfg_.ticks_per_metre));
  off_r_ = static_cast<std::int64_t>(right) - static_cast<std::int64_t>(std::floor(sr_ * cfg_.ticks_per_metre));
}

// ---------------------------------------------------------------------------------------------
// BaseSimulator
// ---------------------------------------------------------------------------------------------

void SimConfig::validate() const {
  drive.validate();
  if (!(feedback_hz >= 1.0 && feedback_hz <= 1000.0))
    throw std::invalid_argument("kobuki-sim feedback_hz: expected 1..1000 Hz, got " + std::to_string(feedback_hz));
  if (!(cmd_timeout >= 0.0) || std::isinf(cmd_timeout))
    throw std::invalid_argument("kobuki-sim cmd_timeout: expected >= 0 s, got " + std::to_string(cmd_timeout));
}

BaseSimulator::BaseSimulator(SimConfig cfg) : cfg_(std::move(cfg)), model_(cfg_.drive), rng_(cfg_.seed) {
  cfg_.validate();
}

BaseSimulator::~BaseSimulator() {
  request_stop();
  join();
  cleanup();
}

void BaseSimulator::cleanup() {
  close_pty();
  if (fifo_rd_ >= 0) ::close(fifo_rd_);
  if (fifo_wr_ >= 0) ::close(fifo_wr_);
  fifo_rd_ = fifo_wr_ = -1;
  if (fifo_created_) ::unlink(cfg_.control_path.c_str());
  fifo_created_ = false;
  for (int& fd : wake_) {
    if (fd >= 0) ::close(fd);
    fd = -1;
  }
  if (log_.is_open()) log_.close();
  opened_ = false;
}

void BaseSimulator::open_pty() {
  const int m = ::posix_openpt(O_RDWR | O_NOCTTY);
  if (m < 0) throw sys_error("posix_openpt", "/dev/ptmx", errno);
  char name[128] = {0};
  if (::grantpt(m) != 0 || ::unlockpt(m) != 0 || ::ptsname_r(m, name, sizeof name) != 0) {
    const int e = errno;
    ::close(m);
    throw sys_error("grantpt/unlockpt/ptsname", "/dev/ptmx", e);
  }
  ::fcntl(m, F_SETFL, ::fcntl(m, F_GETFL) | O_NONBLOCK);
  ::fcntl(m, F_SETFD, FD_CLOEXEC);
  // Put the slave in raw 115200 8N1 before any client opens it (no echo, no CR/LF mangling).
  // The settings persist while the master is open.
  const int s = ::open(name, O_RDWR | O_NOCTTY | O_CLOEXEC);
  if (s < 0) {
    const int e = errno;
    ::close(m);
    throw sys_error("open pty slave", name, e);
  }
  termios tio{};
  if (::tcgetattr(s, &tio) == 0) {
    ::cfmakeraw(&tio);
    tio.c_cflag |= CLOCAL | CREAD;
    ::cfsetispeed(&tio, B115200);
    ::cfsetospeed(&tio, B115200);
    ::tcsetattr(s, TCSANOW, &tio);
  }
  ::close(s);
  std::string path = name;
  if (!cfg_.link_path.empty()) {
    struct stat st {};
    if (::lstat(cfg_.link_path.c_str(), &st) == 0) {
      if (!S_ISLNK(st.st_mode)) {
        ::close(m);
        throw std::runtime_error("kobuki-sim: link path " + cfg_.link_path +
                                 " exists and is not a symlink; refusing to replace it");
      }
      ::unlink(cfg_.link_path.c_str());
    }
    if (::symlink(name, cfg_.link_path.c_str()) != 0) {
      const int e = errno;
      ::close(m);
      throw sys_error("symlink", cfg_.link_path, e);
    }
    link_created_ = true;
  }
  {
    std::lock_guard<std::mutex> lk(mu_);
    master_ = m;
    slave_ = path;
    stats_.pty_open = true;
    stats_.client_connected = false;
  }
  rx_.reset();
  spdlog::info("kobuki-sim: pty slave {}{}", path,
               cfg_.link_path.empty() ? std::string() : " (link " + cfg_.link_path + ")");
  if (cfg_.on_new_pty) cfg_.on_new_pty(path);
}

void BaseSimulator::close_pty() {
  std::string slave;
  {
    std::lock_guard<std::mutex> lk(mu_);
    if (master_ >= 0) ::close(master_);
    master_ = -1;
    pending_out_.clear();
    stats_.pty_open = false;
    stats_.client_connected = false;
    slave = slave_;
  }
  if (link_created_) {
    char buf[PATH_MAX] = {0};
    const ssize_t n = ::readlink(cfg_.link_path.c_str(), buf, sizeof buf - 1);
    if (n > 0 && slave == std::string(buf, static_cast<std::size_t>(n))) ::unlink(cfg_.link_path.c_str());
    link_created_ = false;
  }
}

void BaseSimulator::open() {
  if (opened_) return;
  if (::pipe2(wake_, O_NONBLOCK | O_CLOEXEC) != 0) throw sys_error("pipe2", "(wake pipe)", errno);
  if (!cfg_.log_path.empty()) {
    log_.open(cfg_.log_path, std::ios::out | std::ios::trunc);
    if (!log_) {
      const int e = errno;
      cleanup();
      throw sys_error("cannot open log", cfg_.log_path, e ? e : EIO);
    }
    log_ << "mono_ns,speed_mm_s,radius_mm\n" << std::flush;
  }
  if (!cfg_.control_path.empty()) {
    struct stat st {};
    if (::stat(cfg_.control_path.c_str(), &st) == 0) {
      if (!S_ISFIFO(st.st_mode)) {
        cleanup();
        throw std::runtime_error("kobuki-sim: control path " + cfg_.control_path + " exists and is not a FIFO");
      }
    } else {
      if (::mkfifo(cfg_.control_path.c_str(), 0600) != 0) {
        const int e = errno;
        cleanup();
        throw sys_error("mkfifo", cfg_.control_path, e);
      }
      fifo_created_ = true;
    }
    fifo_rd_ = ::open(cfg_.control_path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC);
    // Our own writer keeps the FIFO from reporting EOF/POLLHUP when external writers close.
    fifo_wr_ = fifo_rd_ >= 0 ? ::open(cfg_.control_path.c_str(), O_WRONLY | O_NONBLOCK | O_CLOEXEC) : -1;
    if (fifo_rd_ < 0 || fifo_wr_ < 0) {
      const int e = errno;
      cleanup();
      throw sys_error("open control FIFO", cfg_.control_path, e);
    }
  }
  try {
    open_pty();
  } catch (...) {
    cleanup();
    throw;
  }
  opened_ = true;
}

void BaseSimulator::start() {
  open();
  if (thread_.joinable()) return;
  stop_.store(false);
  thread_ = std::thread([this] { run(); });
}

void BaseSimulator::request_stop() {
  stop_.store(true);
  if (wake_[1] >= 0) {
    const char c = 'x';
    [[maybe_unused]] ssize_t r = ::write(wake_[1], &c, 1);
  }
}

void BaseSimulator::join() {
  if (thread_.joinable() && thread_.get_id() != std::this_thread::get_id()) thread_.join();
}

std::string BaseSimulator::slave_path() const {
  std::lock_guard<std::mutex> lk(mu_);
  return slave_;
}

SimStats BaseSimulator::stats() const {
  std::lock_guard<std::mutex> lk(mu_);
  SimStats s = stats_;
  s.left_encoder = model_.left_encoder();
  s.right_encoder = model_.right_encoder();
  s.left_speed = model_.left_speed();
  s.right_speed = model_.right_speed();
  return s;
}

std::string BaseSimulator::control(const std::string& line) {
  std::istringstream in(line);
  std::string verb;
  in >> verb;
  if (verb.empty() || verb[0] == '#') return "ok";
  std::vector<std::string> args;
  for (std::string a; in >> a;) args.push_back(a);
  std::transform(verb.begin(), verb.end(), verb.begin(), [](unsigned char c) { return std::tolower(c); });

  auto count_arg = [&](std::uint64_t& n) -> std::string {
    if (args.size() != 1 || !parse_u64(args[0], n) || n == 0 || n > 1000000)
      return "error: " + verb + ": expected one count 1..1000000, got '" + line + "'";
    return {};
  };
  auto secs_arg = [&](double def, double& s) -> std::string {
    s = def;
    if (args.size() > 1 || (args.size() == 1 && !parse_seconds(args[0], s)))
      return "error: " + verb + ": expected optional duration in seconds (0..86400), got '" + line + "'";
    return {};
  };
  const auto now = Clock::now();
  auto until = [&](double s) {
    return now + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(s));
  };

  std::string err;
  std::lock_guard<std::mutex> lk(mu_);
  if (verb == "garbage" || verb == "corrupt" || verb == "drop") {
    std::uint64_t n = 0;
    if (!(err = count_arg(n)).empty()) return err;
    (verb == "garbage" ? faults_.garbage : verb == "corrupt" ? faults_.corrupt : faults_.drop) += n;
  } else if (verb == "bump" || verb == "wheeldrop" || verb == "cliff") {
    double s = 0;
    if (!(err = secs_arg(0.5, s)).empty()) return err;
    (verb == "bump"        ? faults_.bump_until
     : verb == "wheeldrop" ? faults_.wheeldrop_until
                           : faults_.cliff_until) = until(s);
  } else if (verb == "silent") {
    double s = 0;
    if (!(err = secs_arg(0.0, s)).empty()) return err;
    faults_.silent = true;
    faults_.silent_until = args.empty() ? Clock::time_point{} : until(s);
  } else if (verb == "resume") {
    faults_.silent = false;
  } else if (verb == "disconnect") {
    if (!args.empty()) return "error: disconnect takes no argument";
    faults_.disconnect = true;
  } else if (verb == "reconnect") {
    if (!args.empty()) return "error: reconnect takes no argument";
    faults_.reconnect = true;
  } else if (verb == "encoder") {
    std::string joined;
    for (const auto& a : args) joined += (joined.empty() ? "" : ",") + a;
    std::replace(joined.begin(), joined.end(), ',', ' ');
    std::istringstream es(joined);
    std::string a, b, extra;
    std::uint64_t l = 0, r = 0;
    if (!(es >> a >> b) || (es >> extra) || !parse_u64(a, l) || !parse_u64(b, r) || l > 65535 || r > 65535)
      return "error: encoder: expected 'encoder L,R' with 0..65535, got '" + line + "'";
    faults_.set_encoders = std::make_pair(static_cast<std::uint16_t>(l), static_cast<std::uint16_t>(r));
  } else if (verb == "quit" || verb == "exit") {
    stop_.store(true);
  } else {
    return "error: unknown control command '" + verb +
           "' (expected garbage N, corrupt N, drop N, bump [S], wheeldrop [S], cliff [S], silent [S], "
           "resume, disconnect, reconnect, encoder L,R, quit)";
  }
  if (wake_[1] >= 0) {
    const char c = 'c';
    [[maybe_unused]] ssize_t r = ::write(wake_[1], &c, 1);
  }
  spdlog::info("kobuki-sim: control '{}'", line);
  return "ok";
}

bool BaseSimulator::flush_pending() {
  // caller holds mu_. Finishes a partially written packet first, so the byte stream never
  // contains a truncated frame just because the client is slow to read.
  while (!pending_out_.empty() && master_ >= 0) {
    const ssize_t w = ::write(master_, pending_out_.data(), pending_out_.size());
    if (w <= 0) return false;
    pending_out_.erase(pending_out_.begin(), pending_out_.begin() + w);
  }
  return pending_out_.empty();
}

bool BaseSimulator::write_master(const Bytes& b) {
  // caller holds mu_. All or nothing from the reader's point of view: either the whole of `b`
  // is written now or its remainder is queued; false if nothing could be written.
  if (master_ < 0 || b.empty() || !flush_pending()) return false;
  const ssize_t w = ::write(master_, b.data(), b.size());
  if (w <= 0) return false;
  if (static_cast<std::size_t>(w) < b.size()) pending_out_.assign(b.begin() + w, b.end());
  return true;
}

void BaseSimulator::check_connection() {
  // caller holds mu_
  if (master_ < 0) return;
  // Connected: only after a hang-up seen by epoll (a poll here could wait for the tty worker).
  if (stats_.client_connected && !hup_hint_) return;
  hup_hint_ = false;
  pollfd p{master_, POLLIN, 0};
  if (::poll(&p, 1, 0) < 0) return;
  const bool hup = (p.revents & POLLHUP) != 0;
  if (!hup && !stats_.client_connected) {
    stats_.client_connected = true;
    ++stats_.connects;
    spdlog::info("kobuki-sim: client opened {}", slave_);
  } else if (hup && stats_.client_connected) {
    stats_.client_connected = false;
    ::tcflush(master_, TCIOFLUSH);  // nothing stale for the next client
    pending_out_.clear();
    spdlog::info("kobuki-sim: client closed {}", slave_);
  }
}

void BaseSimulator::handle_rx() {
  std::uint8_t buf[1024];
  std::vector<Packet> pkts;
  for (;;) {
    int fd;
    {
      std::lock_guard<std::mutex> lk(mu_);
      fd = master_;
    }
    if (fd < 0) return;
    const ssize_t n = ::read(fd, buf, sizeof buf);
    if (n <= 0) {
      if (n < 0 && errno == EIO) {
        std::lock_guard<std::mutex> lk(mu_);
        hup_hint_ = true;
        check_connection();
      }
      break;
    }
    const bool more = static_cast<std::size_t>(n) == sizeof buf;  // a short read took all there was
    pkts.clear();
    rx_.feed(buf, static_cast<std::size_t>(n), pkts);
    std::lock_guard<std::mutex> lk(mu_);
    for (const auto& p : pkts) {
      for (const auto& s : p.subs) {
        if (s.id == cmd::kBaseControl) {
          if (s.data.size() != 4) {
            ++bad_base_len_;
            continue;
          }
          BaseControl c;
          c.speed_mm_s = static_cast<std::int16_t>(s.data[0] | (s.data[1] << 8));
          c.radius_mm = static_cast<std::int16_t>(s.data[2] | (s.data[3] << 8));
          model_.set_command(c);
          ++stats_.commands;
          stats_.last_command = c;
          last_cmd_time_ = Clock::now();
          if (log_.is_open()) log_ << mono_ns() << ',' << c.speed_mm_s << ',' << c.radius_mm << '\n' << std::flush;
        } else if (is_known_id(Direction::Command, s.id)) {
          if (s.id == cmd::kRequestExtra) version_requested_ = true;
          ++stats_.other_commands;
        }
      }
    }
    const auto& rs = rx_.stats();
    stats_.rx_checksum_errors = rs.checksum_errors;
    stats_.rx_garbage_bytes = rs.garbage_bytes;
    stats_.rx_unknown_subpayloads = rs.unknown_subpayloads;
    stats_.bad_commands = bad_base_len_ + rs.checksum_errors + rs.length_errors + rs.malformed_payloads;
    if (!more) break;  // not a read of an empty line: that would wait for the tty worker
  }
}

void BaseSimulator::handle_control_fifo() {
  char buf[512];
  for (;;) {
    const ssize_t n = ::read(fifo_rd_, buf, sizeof buf);
    if (n <= 0) break;
    fifo_buf_.append(buf, static_cast<std::size_t>(n));
    if (fifo_buf_.size() > 65536) fifo_buf_.clear();  // garbage without newlines
  }
  std::size_t nl;
  while ((nl = fifo_buf_.find('\n')) != std::string::npos) {
    std::string line = fifo_buf_.substr(0, nl);
    fifo_buf_.erase(0, nl + 1);
    if (!line.empty() && line.back() == '\r') line.pop_back();
    const std::string r = control(line);
    if (r != "ok") spdlog::warn("kobuki-sim: {}", r);
  }
}

std::vector<SubPayload> BaseSimulator::feedback(Clock::time_point now, std::uint16_t stamp) {
  CoreSensors cs;
  cs.timestamp_ms = stamp;
  cs.bumper = now < faults_.bump_until ? kBumperCentre : 0;
  cs.wheel_drop = now < faults_.wheeldrop_until ? (kWheelDropLeft | kWheelDropRight) : 0;
  cs.cliff = now < faults_.cliff_until ? kCliffCentre : 0;
  cs.left_encoder = model_.left_encoder();
  cs.right_encoder = model_.right_encoder();
  cs.left_pwm = pwm_of(model_.left_speed(), cfg_.drive.max_speed);
  cs.right_pwm = pwm_of(model_.right_speed(), cfg_.drive.max_speed);
  cs.battery = cfg_.battery;
  std::vector<SubPayload> subs;
  subs.push_back(encode_core_sensors(cs));
  double deg = std::remainder(model_.heading(), 2.0 * kPi) * 180.0 / kPi;
  Inertia in;
  in.angle_centideg = static_cast<std::int16_t>(std::clamp(std::round(deg * 100.0), -18000.0, 18000.0));
  in.rate_centideg_s =
      static_cast<std::int16_t>(std::clamp(std::round(model_.yaw_rate() * 180.0 / kPi * 100.0), -32768.0, 32767.0));
  subs.push_back(encode_inertia(in));
  auto amps = [&](double v) {
    return static_cast<std::uint8_t>(std::min(255.0, 5.0 + 60.0 * std::abs(v) / cfg_.drive.max_speed));
  };
  subs.push_back(SubPayload{fb::kCurrent, {amps(model_.left_speed()), amps(model_.right_speed())}});
  if (version_requested_) {
    version_requested_ = false;
    subs.push_back(SubPayload{fb::kHardware, {4, 0, 1, 0}});  // hardware 1.0.4
    subs.push_back(SubPayload{fb::kFirmware, {0, 2, 1, 0}});  // firmware 1.2.0
    subs.push_back(SubPayload{fb::kUniqueDeviceId, {0x53, 0x49, 0x4D, 0, 1, 0, 0, 0, 2, 0, 0, 0}});
  }
  if (cfg_.unknown_every > 0 && tick_count_ % cfg_.unknown_every == 0) {
    // An id no Kobuki driver knows, with header-like bytes inside: framing must use lengths.
    std::uniform_int_distribution<int> len(0, 6), byte(0, 255);
    SubPayload u{kUnknownId, {kHeader0, kHeader1}};
    for (int i = len(rng_); i > 0; --i) u.data.push_back(static_cast<std::uint8_t>(byte(rng_)));
    subs.push_back(std::move(u));
  }
  return subs;
}

void BaseSimulator::send_garbage() {
  if (faults_.garbage == 0) return;
  // Garbage never contains the first header byte, so exactly N bytes are skipped by a reader.
  std::uniform_int_distribution<int> byte(0, 254);
  Bytes g;
  const std::uint64_t n = std::min<std::uint64_t>(faults_.garbage, 2048);
  for (std::uint64_t i = 0; i < n; ++i) {
    int v = byte(rng_);
    if (v >= kHeader0) ++v;
    g.push_back(static_cast<std::uint8_t>(v));
  }
  if (write_master(g)) {
    faults_.garbage -= n;
    stats_.garbage_sent += n;
  }
}

void BaseSimulator::tick(Clock::time_point now, double dt) {
  std::lock_guard<std::mutex> lk(mu_);
  check_connection();
  if (faults_.set_encoders) {
    model_.set_encoders(faults_.set_encoders->first, faults_.set_encoders->second);
    faults_.set_encoders.reset();
  }
  if (cfg_.cmd_timeout > 0.0 && stats_.last_command &&
      now - last_cmd_time_ > std::chrono::duration<double>(cfg_.cmd_timeout)) {
    model_.set_target(0.0, 0.0);
  }
  model_.step(dt);
  sim_ms_ += dt * 1000.0;
  ++tick_count_;
  const auto stamp = static_cast<std::uint16_t>(static_cast<std::uint64_t>(std::llround(sim_ms_)) & 0xFFFF);
  stats_.timestamp_ms = stamp;
  if (faults_.silent && faults_.silent_until != Clock::time_point{} && now >= faults_.silent_until)
    faults_.silent = false;
  if (faults_.silent) return;
  if (master_ < 0 || !stats_.client_connected) {
    ++stats_.feedback_unsent;
    return;
  }
  if (faults_.drop > 0) {
    --faults_.drop;
    ++stats_.feedback_dropped;
    return;
  }
  Bytes pkt = encode_packet(feedback(now, stamp));
  if (faults_.corrupt > 0) {
    --faults_.corrupt;
    pkt.back() = static_cast<std::uint8_t>(pkt.back() ^ 0xFF);
    ++stats_.feedback_corrupted;
  }
  send_garbage();
  if (write_master(pkt)) {
    ++stats_.feedback_sent;
  } else {
    ++stats_.feedback_unsent;
  }
}

// The master in the run thread's epoll (edge-triggered), again after it was reopened.
void BaseSimulator::watch_master() {
  int m;
  {
    std::lock_guard<std::mutex> lk(mu_);
    m = master_;
  }
  if (m == ep_master_) return;
  ep_master_ = -1;  // a closed descriptor left the epoll by itself
  if (m < 0) return;
  epoll_event ev{};
  ev.events = EPOLLIN | EPOLLET;
  ev.data.fd = m;
  if (::epoll_ctl(ep_, EPOLL_CTL_ADD, m, &ev) == 0) {
    ep_master_ = m;
  } else {
    spdlog::error("kobuki-sim: epoll on the pty master: {}", std::strerror(errno));
  }
}

void BaseSimulator::run() {
  open();
  ep_ = ::epoll_create1(EPOLL_CLOEXEC);
  if (ep_ < 0) {
    spdlog::error("kobuki-sim: epoll_create1: {}; the simulated base stops", std::strerror(errno));
    return;
  }
  for (const int fd : {wake_[0], fifo_rd_}) {
    if (fd < 0) continue;
    epoll_event ev{};
    ev.events = EPOLLIN;
    ev.data.fd = fd;
    ::epoll_ctl(ep_, EPOLL_CTL_ADD, fd, &ev);
  }
  const auto period =
      std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(1.0 / cfg_.feedback_hz));
  auto next = Clock::now() + period;
  while (!stop_.load()) {
    // Deferred actions requested by control().
    bool do_disc = false, do_reco = false;
    {
      std::lock_guard<std::mutex> lk(mu_);
      do_disc = std::exchange(faults_.disconnect, false);
      do_reco = std::exchange(faults_.reconnect, false);
    }
    if (do_disc && master_ >= 0) {
      close_pty();
      std::lock_guard<std::mutex> lk(mu_);
      ++stats_.disconnects;
      spdlog::info("kobuki-sim: master closed (disconnect)");
    }
    if (do_reco && master_ < 0) {
      try {
        open_pty();
      } catch (const std::exception& e) {
        spdlog::error("{}", e.what());
      }
    }

    auto now = Clock::now();
    if (now >= next) {
      double dt = std::chrono::duration<double>(period).count();
      if (now - next > 5 * period) {  // far behind (stopped/starved): integrate the gap in one step
        dt += std::chrono::duration<double>(now - next).count();
        next = now;
      }
      next += period;
      tick(now, dt);
      continue;
    }
    watch_master();
    const auto wait = std::chrono::duration_cast<std::chrono::milliseconds>(next - now).count() + 1;
    epoll_event evs[4];
    const int pr = ::epoll_wait(ep_, evs, 4, static_cast<int>(std::max<long long>(0, wait)));
    for (int i = 0; i < pr; ++i) {
      const int fd = evs[i].data.fd;
      if (fd == wake_[0]) {
        char b[64];
        while (::read(wake_[0], b, sizeof b) > 0) {
        }
      } else if (fd == fifo_rd_) {
        handle_control_fifo();
      } else if (fd == ep_master_) {
        {
          std::lock_guard<std::mutex> lk(mu_);
          if (evs[i].events & (EPOLLHUP | EPOLLERR)) hup_hint_ = true;
          check_connection();  // bytes from a client that just opened the line: connected now
        }
        // Every edge is read (edge-triggered: bytes left unread would raise no new event).
        if (evs[i].events & EPOLLIN) handle_rx();
      }
    }
  }
  ::close(ep_);
  ep_ = ep_master_ = -1;
  // Leave the wheels stopped for anyone inspecting stats after exit.
  std::lock_guard<std::mutex> lk(mu_);
  model_.set_target(0.0, 0.0);
}

}  // namespace ncs::kobuki
