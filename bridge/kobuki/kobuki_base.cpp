#include "bridge/kobuki/kobuki_base.hpp"

#include <cstdio>

namespace ncs::kobuki {

using Clock = std::chrono::steady_clock;

KobukiBase::KobukiBase() : KobukiBase(Options{}) {}

KobukiBase::KobukiBase(const Options& opt) : opt_(opt), odom_(opt.ticks_per_metre, opt.wheelbase) {
  if (!(opt.max_speed > 0.0))
    throw std::invalid_argument("kobuki.max_speed: expected > 0 m/s, got " + std::to_string(opt.max_speed));
}

KobukiBase::~KobukiBase() { close(); }

void KobukiBase::close() noexcept {
  if (port_.is_open()) stop();
  port_.close();
}

void KobukiBase::open(const std::string& path, std::chrono::milliseconds timeout, int inherited_fd) {
  port_.close();
  parser_.reset();
  latest_.reset();
  last_feedback_.reset();
  odom_.rebase();
  if (inherited_fd >= 0)
    port_.adopt(inherited_fd, path, opt_.baud);  // throws SerialError
  else
    port_.open(path, opt_.baud);  // exclusive; throws SerialError (Kind::Busy names the holder)
  const auto start_stats = parser_.stats();
  const auto deadline = Clock::now() + timeout;
  for (;;) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now());
    PollResult r = poll(left.count() > 0 ? left : std::chrono::milliseconds(0));
    if (r.packets > 0) return;
    if (r.hangup) {
      throw KobukiError("kobuki " + path + ": serial line hung up while waiting for feedback (" + r.error + ")");
    }
    if (Clock::now() >= deadline) {
      const auto& s = parser_.stats();
      char msg[256];
      std::snprintf(msg, sizeof msg,
                    ": no valid feedback within %.3f s (received %llu bytes, %llu garbage, "
                    "%llu checksum errors, %llu packets without CoreSensors)",
                    static_cast<double>(timeout.count()) / 1000.0,
                    static_cast<unsigned long long>(s.bytes_in - start_stats.bytes_in),
                    static_cast<unsigned long long>(s.garbage_bytes - start_stats.garbage_bytes),
                    static_cast<unsigned long long>(s.checksum_errors - start_stats.checksum_errors),
                    static_cast<unsigned long long>(s.packets - start_stats.packets));
      port_.close();
      throw KobukiError("kobuki " + path + msg);
    }
  }
}

void KobukiBase::process(const std::uint8_t* data, std::size_t n, PollResult& r) {
  scratch_.clear();
  parser_.feed(data, n, scratch_);
  for (const auto& p : scratch_) {
    const Feedback f = decode_feedback(p);
    if (f.inertia) inertia_ = f.inertia;
    if (!f.core) continue;
    const CoreSensors& s = *f.core;
    odom_.update(s);
    ++core_sensors_;
    ++r.packets;
    r.bumper |= s.bumper;
    r.wheel_drop |= s.wheel_drop;
    r.cliff |= s.cliff;
    r.latest = s;
    r.samples.push_back(s);
    latest_ = s;
    last_feedback_ = Clock::now();
  }
}

PollResult KobukiBase::poll(std::chrono::milliseconds timeout) {
  PollResult r;
  if (!port_.is_open()) {
    r.hangup = port_.hung_up();
    r.error = "kobuki " + port_.path() + ": serial port is not open";
    return r;
  }
  std::uint8_t buf[512];
  const auto deadline = Clock::now() + timeout;
  for (;;) {
    auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now());
    if (left.count() < 0) left = std::chrono::milliseconds(0);
    // Once feedback arrived in this call, only drain what is already there.
    const ReadResult rr = port_.read(buf, sizeof buf, r.packets > 0 ? std::chrono::milliseconds(0) : left);
    if (rr.status == ReadResult::Status::Data) {
      process(buf, rr.n, r);
      continue;
    }
    if (rr.status == ReadResult::Status::HangUp) {
      r.hangup = true;
      r.error = rr.message;
      ++hangups_;
      return r;
    }
    if (rr.status == ReadResult::Status::Error) {
      r.error = rr.message;
      return r;
    }
    // Timeout: done if we already have feedback or the deadline passed.
    if (r.packets > 0 || Clock::now() >= deadline) return r;
  }
}

void KobukiBase::command(double speed_mps, double radius_m) {
  command_raw(base_control_from_si(speed_mps, radius_m, opt_.max_speed));
}

void KobukiBase::command_raw(const BaseControl& c) {
  const Bytes b = encode_base_control(c);
  const bool was_open = port_.is_open();
  try {
    port_.write_all(b.data(), b.size(), opt_.write_timeout);
  } catch (const SerialError& e) {
    ++write_errors_;
    if (e.hangup() && was_open) ++hangups_;
    throw;
  }
  ++commands_sent_;
  last_cmd_ = c;
}

bool KobukiBase::stop() noexcept {
  try {
    command_raw(BaseControl{0, 0});
    return true;
  } catch (...) {
    return false;
  }
}

KobukiCounters KobukiBase::counters() const {
  const auto& s = parser_.stats();
  KobukiCounters c;
  c.bytes_received = s.bytes_in;
  c.packets = s.packets;
  c.core_sensors = core_sensors_;
  c.garbage_bytes = s.garbage_bytes;
  c.checksum_errors = s.checksum_errors;
  c.length_errors = s.length_errors;
  c.unknown_subpayloads = s.unknown_subpayloads;
  c.malformed_payloads = s.malformed_payloads;
  c.commands_sent = commands_sent_;
  c.write_errors = write_errors_;
  c.hangups = hangups_;
  return c;
}

Clock::duration KobukiBase::last_feedback_age() const {
  if (!last_feedback_) return Clock::duration::max();
  return Clock::now() - *last_feedback_;
}

}  // namespace ncs::kobuki
