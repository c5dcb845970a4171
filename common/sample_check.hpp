// What a node checks on every sample it takes from DDS before using it (pure, no DDS): the
// loop name, the sample index k, finite values and sequence lengths. A rejected sample is
// counted per reason, logged rate-limited, and never applied. See docs/TOPICS.md ("Input checks").
#pragma once

#include <array>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <functional>
#include <initializer_list>
#include <map>
#include <mutex>
#include <string>
#include <string_view>

#include "common/clock_config.hpp"

namespace ncs {

// Why a sample was rejected. When several apply, the first in this order is counted.
enum class Reject : std::uint8_t {
  WrongLoop,  // header.loop (or the loop field of a status sample) is not the loop of the topic
  NonFinite,  // a value (or the sample time t) is NaN or infinite
  BadLength,  // a sequence does not have the length the loop's plant order (or r) requires
  BadField,   // another field out of its domain (channel statistics of the wrong direction)
  StaleK,     // lockstep: k below the expected one; real time: k older than the last accepted one
  FutureK,    // lockstep: k above the expected one; real time: k past the run's last k plus a window
};
inline constexpr std::size_t kRejectReasons = 6;
const char* to_string(Reject r);

// Real time: a k up to this many samples past the run's last k is still accepted.
inline constexpr std::uint64_t kRealtimeKWindow = 3;
// A rejection reason is logged the first time, then at most once per this interval with the count.
inline constexpr std::int64_t kRejectLogIntervalNs = 5000000000LL;

struct SampleRules {
  std::string topic;        // the signal guarded ("state", "input", ...): names counts and logs
  std::string loop;         // the loop the topic belongs to
  bool lockstep{true};      // lockstep: k must equal the expected k; real time: monotonic and bounded
  bool check_k{true};       // false for topics without a sample index (heartbeat, statistics)
  bool strict{true};        // real time: k must exceed the last accepted k (false: may repeat it)
  std::uint64_t last_k{0};  // real time: the largest k of the run
  std::uint64_t window{kRealtimeKWindow};
};

// The rules of one input topic of a loop: "state", "measurement", "measurement_q", "command",
// "command_q", "input", "telemetry", "uplink_stats", "downlink_stats", "heartbeat".
// Real-time last k: duration / period samples, times clock.state_rate_factor for the state.
SampleRules sample_rules(const ClockConfig& clock, const std::string& loop, const std::string& topic);

// Checks samples of one topic. Use from one thread at a time (a reader's callback); the counts
// may be read from any thread. Per sample: begin(), the checks, then accept().
class SampleCheck {
 public:
  using Sink = std::function<void(const std::string&)>;
  // sink receives the log lines (default: spdlog warning).
  explicit SampleCheck(SampleRules rules, Sink sink = {});
  SampleCheck(const SampleCheck&) = delete;
  SampleCheck& operator=(const SampleCheck&) = delete;

  // Starts a sample: its loop and (for topics with check_k) its k.
  SampleCheck& begin(std::string_view loop, std::uint64_t k = 0);
  // Lockstep: the k the node expects for this sample (default: one past the last accepted, 0 first).
  SampleCheck& expect(std::uint64_t k);
  // Lockstep: the node expects no sample yet (any k counts as future_k).
  SampleCheck& expect_none();
  SampleCheck& finite(double v, const char* what);
  template <typename Seq>
  SampleCheck& finite_seq(const Seq& s, const char* what) {
    for (std::size_t i = 0; i < s.size(); ++i)
      if (!std::isfinite(s[i])) return note_non_finite(what, i, s[i]);
    return *this;
  }
  SampleCheck& length(std::size_t got, std::size_t want, const char* what);
  // got must be a or b (e.g. a pose of 0 or 3 values).
  SampleCheck& length_either(std::size_t got, std::size_t a, std::size_t b, const char* what);
  SampleCheck& field(bool ok, const char* what);

  // True: the sample may be used (real time: its k becomes the last accepted). False: rejected,
  // counted and logged (rate-limited); the caller drops it.
  bool accept();
  bool accept(std::int64_t now_ns);
  // Logs the counts not yet reported (call on finish).
  void report_pending();

  std::uint64_t count(Reject r) const { return counts_[static_cast<std::size_t>(r)].load(std::memory_order_relaxed); }
  std::uint64_t rejected() const;
  std::uint64_t accepted() const { return accepted_.load(std::memory_order_relaxed); }
  bool has_accepted() const { return accepted() > 0; }
  std::uint64_t last_accepted_k() const { return last_k_; }
  const SampleRules& rules() const { return rules_; }
  // The message of the last rejection ("" if none): what failed and the values.
  const std::string& last_message() const { return last_message_; }

 private:
  SampleCheck& note_non_finite(const char* what, std::size_t i, double v);
  bool fail(Reject r);
  void log(Reject r, std::int64_t now_ns);

  SampleRules rules_;
  Sink sink_;
  std::array<std::atomic<std::uint64_t>, kRejectReasons> counts_{};
  std::atomic<std::uint64_t> accepted_{0};
  std::uint64_t last_k_{0};
  // Per sample.
  unsigned failed_{0};  // bit mask over Reject
  std::string_view loop_;
  std::uint64_t k_{0};
  bool have_expected_{false};
  bool expect_none_{false};
  std::uint64_t expected_{0};
  std::string what_;
  std::string last_message_;
  // Rate limiting, per reason (log_mutex_: report_pending may run on another thread).
  std::mutex log_mutex_;
  std::array<std::int64_t, kRejectReasons> last_log_ns_{};
  std::array<std::uint64_t, kRejectReasons> logged_count_{};
};

// Rejection counts as "topic.reason" -> count.
using RejectTable = std::map<std::string, std::uint64_t>;
void add_counts(const SampleCheck& c, RejectTable& t);
// The heartbeat detail text of the counts: "rejected state.wrong_loop=3 state.stale_k=1"
// (nonzero counts only; "" when nothing was rejected).
std::string rejection_detail(const RejectTable& t);
std::string rejection_detail(std::initializer_list<const SampleCheck*> checks);
// Parses the counts back out of a heartbeat detail (the tokens after "rejected"); {} if none.
RejectTable parse_rejections(std::string_view detail);

// Control law output: names the first non-finite quantity as "v = nan" or "theta_hat[1] = inf";
// "" when all are finite.
struct Quantity {
  const char* name;
  const double* data;
  std::size_t size;
};
std::string first_non_finite(std::initializer_list<Quantity> qs);
// "[1.5, -2]" with 17 significant digits.
std::string format_values(const double* data, std::size_t size);

}  // namespace ncs
