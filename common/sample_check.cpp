#include "common/monotonic.hpp"
#include "common/sample_check.hpp"
#include "common/topics.hpp"

#include <chrono>
#include <cstdio>
#include <sstream>

#include <spdlog/spdlog.h>

namespace ncs {
namespace {

constexpr const char* kNames[kRejectReasons] = {"wrong_loop", "non_finite", "bad_length",
                                                "bad_field",  "stale_k",    "future_k"};

std::string num(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

bool ends_with(const std::string& s, const std::string& tail) {
  return s.size() >= tail.size() && s.compare(s.size() - tail.size(), tail.size(), tail) == 0;
}

}  // namespace

const char* to_string(Reject r) { return kNames[static_cast<std::size_t>(r)]; }

SampleRules sample_rules(const ClockConfig& clock, const std::string& loop, const std::string& topic) {
  SampleRules r;
  r.topic = topic;
  r.loop = loop;
  r.lockstep = clock.mode == ClockMode::Lockstep;
  r.check_k = !(topic == topic::kHeartbeat || ends_with(topic, "_stats"));
  r.strict = topic != topic::kInput;  // the real-time actuator repeats the last k when it applies the safe input
  const double per_period = (!r.lockstep && topic == topic::kState) ? clock.state_rate_factor : 1.0;
  r.last_k = clock.last_sample(per_period);
  return r;
}

SampleCheck::SampleCheck(SampleRules rules, Sink sink) : rules_(std::move(rules)), sink_(std::move(sink)) {
  if (!sink_) sink_ = [](const std::string& m) { spdlog::warn("{}", m); };
}

SampleCheck& SampleCheck::begin(std::string_view loop, std::uint64_t k) {
  failed_ = 0;
  what_.clear();
  have_expected_ = false;
  expect_none_ = false;
  loop_ = loop;
  k_ = k;
  if (loop != rules_.loop) {
    fail(Reject::WrongLoop);
    what_ = "loop '" + std::string(loop) + "' on a topic of loop '" + rules_.loop + "'";
  }
  return *this;
}

SampleCheck& SampleCheck::expect(std::uint64_t k) {
  have_expected_ = true;
  expected_ = k;
  return *this;
}

SampleCheck& SampleCheck::expect_none() {
  expect_none_ = true;
  return *this;
}

bool SampleCheck::fail(Reject r) {
  // True when r outranks every failure noted so far: the caller then describes it in what_.
  const unsigned bit = 1u << static_cast<unsigned>(r);
  const bool outranks = (failed_ & ((bit << 1) - 1)) == 0;
  failed_ |= bit;
  return outranks;
}

SampleCheck& SampleCheck::note_non_finite(const char* what, std::size_t i, double v) {
  if (fail(Reject::NonFinite)) what_ = std::string(what) + "[" + std::to_string(i) + "] = " + num(v);
  return *this;
}

SampleCheck& SampleCheck::finite(double v, const char* what) {
  if (std::isfinite(v)) return *this;
  if (fail(Reject::NonFinite)) what_ = std::string(what) + " = " + num(v);
  return *this;
}

SampleCheck& SampleCheck::length(std::size_t got, std::size_t want, const char* what) {
  if (got == want) return *this;
  if (fail(Reject::BadLength))
    what_ = std::string(what) + " has " + std::to_string(got) + " values, expected " + std::to_string(want);
  return *this;
}

SampleCheck& SampleCheck::length_either(std::size_t got, std::size_t a, std::size_t b, const char* what) {
  if (got == a || got == b) return *this;
  if (fail(Reject::BadLength))
    what_ = std::string(what) + " has " + std::to_string(got) + " values, expected " + std::to_string(a) + " or " +
            std::to_string(b);
  return *this;
}

SampleCheck& SampleCheck::field(bool ok, const char* what) {
  if (ok) return *this;
  if (fail(Reject::BadField)) what_ = what;
  return *this;
}

bool SampleCheck::accept() { return accept(monotonic_ns()); }

bool SampleCheck::accept(std::int64_t now_ns) {
  if (failed_ == 0 && rules_.check_k) {
    const std::string k = std::to_string(k_);
    if (rules_.lockstep) {
      if (expect_none_) {
        fail(Reject::FutureK);
        what_ = "k = " + k + " before any sample is expected";
      } else {
        const std::uint64_t e = have_expected_ ? expected_ : (has_accepted() ? last_k_ + 1 : 0);
        if (k_ != e) {
          fail(k_ < e ? Reject::StaleK : Reject::FutureK);
          what_ = "k = " + k + ", expected k = " + std::to_string(e);
        }
      }
    } else if (has_accepted() && (rules_.strict ? k_ <= last_k_ : k_ < last_k_)) {
      fail(Reject::StaleK);
      what_ = "k = " + k + ", last accepted k = " + std::to_string(last_k_);
    } else if (k_ > rules_.last_k + rules_.window) {
      fail(Reject::FutureK);
      what_ = "k = " + k + " beyond the run's last k = " + std::to_string(rules_.last_k) + " + " +
              std::to_string(rules_.window);
    }
  }
  if (failed_ == 0) {
    if (rules_.check_k) last_k_ = k_;
    accepted_.fetch_add(1, std::memory_order_relaxed);
    return true;
  }
  std::size_t r = 0;
  while (!(failed_ & (1u << r))) ++r;
  counts_[r].fetch_add(1, std::memory_order_relaxed);
  last_message_ = what_;
  log(static_cast<Reject>(r), now_ns);
  failed_ = 0;
  return false;
}

void SampleCheck::log(Reject r, std::int64_t now_ns) {
  std::lock_guard<std::mutex> lock(log_mutex_);
  const auto i = static_cast<std::size_t>(r);
  const std::uint64_t total = count(r);
  const std::string head = "loop " + rules_.loop + ": rejected ";
  if (logged_count_[i] == 0) {
    sink_(head + "a " + rules_.topic + " sample (" + kNames[i] + ": " + last_message_ + "); further " + kNames[i] +
          " rejections on " + rules_.topic + " are logged at most every " +
          std::to_string(kRejectLogIntervalNs / 1000000000LL) + " s");
  } else if (now_ns - last_log_ns_[i] >= kRejectLogIntervalNs) {
    sink_(head + std::to_string(total - logged_count_[i]) + " more " + rules_.topic + " samples (" + kNames[i] + "), " +
          std::to_string(total) + " in all; latest: " + last_message_);
  } else {
    return;
  }
  last_log_ns_[i] = now_ns;
  logged_count_[i] = total;
}

void SampleCheck::report_pending() {
  std::lock_guard<std::mutex> lock(log_mutex_);
  for (std::size_t i = 0; i < kRejectReasons; ++i) {
    const std::uint64_t total = counts_[i].load(std::memory_order_relaxed);
    if (total <= logged_count_[i]) continue;
    sink_("loop " + rules_.loop + ": rejected " + std::to_string(total - logged_count_[i]) + " more " + rules_.topic +
          " samples (" + kNames[i] + "), " + std::to_string(total) + " in all");
    logged_count_[i] = total;
  }
}

std::uint64_t SampleCheck::rejected() const {
  std::uint64_t n = 0;
  for (const auto& c : counts_) n += c.load(std::memory_order_relaxed);
  return n;
}

void add_counts(const SampleCheck& c, RejectTable& t) {
  for (std::size_t i = 0; i < kRejectReasons; ++i)
    if (const auto n = c.count(static_cast<Reject>(i))) t[c.rules().topic + "." + kNames[i]] += n;
}

std::string rejection_detail(const RejectTable& t) {
  std::string out;
  for (const auto& [key, n] : t) {
    if (n == 0) continue;
    out += (out.empty() ? "rejected " : " ") + key + "=" + std::to_string(n);
  }
  return out;
}

std::string rejection_detail(std::initializer_list<const SampleCheck*> checks) {
  RejectTable t;
  for (const auto* c : checks)
    if (c) add_counts(*c, t);
  return rejection_detail(t);
}

RejectTable parse_rejections(std::string_view detail) {
  RejectTable t;
  std::size_t pos = 0;
  while (true) {  // the token "rejected" at the start or after a space
    pos = detail.find("rejected ", pos);
    if (pos == std::string_view::npos) return t;
    if (pos == 0 || detail[pos - 1] == ' ' || detail[pos - 1] == '|') break;
    ++pos;
  }
  std::istringstream in{std::string(detail.substr(pos + 9))};
  std::string tok;
  while (in >> tok) {
    const auto eq = tok.find('=');
    const auto dot = tok.find('.');
    if (eq == std::string::npos || dot == std::string::npos || dot > eq || eq + 1 >= tok.size()) break;
    std::uint64_t n = 0;
    bool digits = true;
    for (std::size_t i = eq + 1; i < tok.size(); ++i) {
      if (tok[i] < '0' || tok[i] > '9') {
        digits = false;
        break;
      }
      n = n * 10 + static_cast<std::uint64_t>(tok[i] - '0');
    }
    if (!digits) break;
    t[tok.substr(0, eq)] += n;
  }
  return t;
}

std::string format_values(const double* data, std::size_t size) {
  std::string s = "[";
  for (std::size_t i = 0; i < size; ++i) s += (i ? ", " : "") + num(data[i]);
  return s + "]";
}

std::string first_non_finite(std::initializer_list<Quantity> qs) {
  for (const auto& q : qs)
    for (std::size_t i = 0; i < q.size; ++i)
      if (!std::isfinite(q.data[i]))
        return std::string(q.name) + (q.size > 1 ? "[" + std::to_string(i) + "]" : std::string()) + " = " +
               num(q.data[i]);
  return {};
}

}  // namespace ncs
