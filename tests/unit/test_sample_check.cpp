// The input checker of every node (common/sample_check.*): loop, k per clock mode, finite values,
// lengths, the priority of reasons, counts, rate-limited logging, the heartbeat detail format.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <vector>

#include "common/sample_check.hpp"
#include "common/scenario.hpp"

namespace ncs {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

SampleRules rules(bool lockstep, std::uint64_t last_k = 100, bool strict = true) {
  SampleRules r;
  r.topic = "state";
  r.loop = "a";
  r.lockstep = lockstep;
  r.last_k = last_k;
  r.strict = strict;
  return r;
}

struct Logged {
  std::vector<std::string> lines;
  SampleCheck::Sink sink() {
    return [this](const std::string& m) { lines.push_back(m); };
  }
};

TEST(SampleCheck, LockstepAcceptsExactlyTheNextK) {
  Logged log;
  SampleCheck c(rules(true), log.sink());
  EXPECT_TRUE(c.begin("a", 0).accept(0));
  EXPECT_TRUE(c.begin("a", 1).accept(0));
  EXPECT_FALSE(c.begin("a", 1).accept(0));  // duplicate
  EXPECT_EQ(c.count(Reject::StaleK), 1u);
  EXPECT_FALSE(c.begin("a", 0).accept(0));  // old
  EXPECT_EQ(c.count(Reject::StaleK), 2u);
  EXPECT_FALSE(c.begin("a", 1000000000000000ULL).accept(0));
  EXPECT_EQ(c.count(Reject::FutureK), 1u);
  EXPECT_FALSE(c.begin("a", 3).accept(0));  // skips 2
  EXPECT_EQ(c.count(Reject::FutureK), 2u);
  // The flow goes on: the rejected samples changed nothing.
  EXPECT_TRUE(c.begin("a", 2).accept(0));
  EXPECT_EQ(c.last_accepted_k(), 2u);
  EXPECT_EQ(c.accepted(), 3u);
  EXPECT_EQ(c.rejected(), 4u);
}

TEST(SampleCheck, LockstepExplicitExpectation) {
  SampleCheck c(rules(true), [](const std::string&) {});
  EXPECT_FALSE(c.begin("a", 0).expect_none().accept(0));
  EXPECT_EQ(c.count(Reject::FutureK), 1u);
  EXPECT_TRUE(c.begin("a", 7).expect(7).accept(0));
  EXPECT_FALSE(c.begin("a", 7).expect(8).accept(0));
  EXPECT_EQ(c.count(Reject::StaleK), 1u);
  EXPECT_EQ(c.last_message(), "k = 7, expected k = 8");
}

TEST(SampleCheck, RealtimeMonotonicAndBounded) {
  SampleCheck c(rules(false, 100), [](const std::string&) {});
  EXPECT_TRUE(c.begin("a", 5).accept(0));  // a late joiner may start anywhere
  EXPECT_TRUE(c.begin("a", 9).accept(0));  // gaps are fine (drops)
  EXPECT_FALSE(c.begin("a", 9).accept(0));
  EXPECT_FALSE(c.begin("a", 0).accept(0));
  EXPECT_EQ(c.count(Reject::StaleK), 2u);
  EXPECT_TRUE(c.begin("a", 100 + kRealtimeKWindow).accept(0));
  EXPECT_FALSE(c.begin("a", 101 + kRealtimeKWindow).accept(0));
  EXPECT_FALSE(c.begin("a", 1000000000000000ULL).accept(0));
  EXPECT_EQ(c.count(Reject::FutureK), 2u);
  EXPECT_EQ(c.last_accepted_k(), 100 + kRealtimeKWindow);
}

TEST(SampleCheck, RealtimeNonStrictAllowsRepeatedK) {
  SampleCheck c(rules(false, 100, false), [](const std::string&) {});
  EXPECT_TRUE(c.begin("a", 4).accept(0));
  EXPECT_TRUE(c.begin("a", 4).accept(0));
  EXPECT_FALSE(c.begin("a", 3).accept(0));
  EXPECT_EQ(c.count(Reject::StaleK), 1u);
}

TEST(SampleCheck, FutureKIsNeverRecordedAsLastAccepted) {
  SampleCheck c(rules(false, 10), [](const std::string&) {});
  EXPECT_FALSE(c.begin("a", 1000000000000000ULL).accept(0));
  EXPECT_TRUE(c.begin("a", 0).accept(0));  // a huge k did not poison the stream
}

TEST(SampleCheck, ContentAndPriority) {
  SampleCheck c(rules(false), [](const std::string&) {});
  const std::vector<double> ok{1.0, 2.0}, nan{1.0, kNaN}, shorter{1.0};
  EXPECT_TRUE(c.begin("a", 1).finite_seq(ok, "x").length(ok.size(), 2, "x").finite(0.5, "t").accept(0));
  EXPECT_FALSE(c.begin("a", 2).finite_seq(nan, "x").length(nan.size(), 2, "x").accept(0));
  EXPECT_EQ(c.count(Reject::NonFinite), 1u);
  EXPECT_EQ(c.last_message(), "x[1] = nan");
  EXPECT_FALSE(c.begin("a", 2).finite(kInf, "u").accept(0));
  EXPECT_EQ(c.count(Reject::NonFinite), 2u);
  EXPECT_FALSE(c.begin("a", 2).finite_seq(shorter, "x").length(shorter.size(), 2, "x").accept(0));
  EXPECT_EQ(c.count(Reject::BadLength), 1u);
  EXPECT_EQ(c.last_message(), "x has 1 values, expected 2");
  EXPECT_FALSE(c.begin("a", 2).length_either(2, 0, 3, "pose").accept(0));
  EXPECT_EQ(c.count(Reject::BadLength), 2u);
  EXPECT_FALSE(c.begin("a", 2).field(false, "direction 'x'").accept(0));
  EXPECT_EQ(c.count(Reject::BadField), 1u);
  // Several faults: the first of wrong_loop, non_finite, bad_length, bad_field, stale_k, future_k counts.
  EXPECT_FALSE(c.begin("b", 0).finite(kNaN, "t").length(0, 2, "x").accept(0));
  EXPECT_EQ(c.count(Reject::WrongLoop), 1u);
  EXPECT_EQ(c.last_message(), "loop 'b' on a topic of loop 'a'");
  EXPECT_FALSE(c.begin("a", 0).length(0, 2, "x").finite(kNaN, "t").accept(0));  // stale and short and NaN
  EXPECT_EQ(c.count(Reject::NonFinite), 3u);
  EXPECT_EQ(c.last_message(), "t = nan");
  EXPECT_EQ(c.count(Reject::StaleK), 0u);
  EXPECT_TRUE(c.begin("a", 2).accept(0));
}

TEST(SampleCheck, StatusTopicsCheckNoK) {
  SampleRules r = rules(true);
  r.check_k = false;
  SampleCheck c(r, [](const std::string&) {});
  EXPECT_TRUE(c.begin("a").accept(0));
  EXPECT_TRUE(c.begin("a").accept(0));
  EXPECT_FALSE(c.begin("other").accept(0));
  EXPECT_EQ(c.count(Reject::WrongLoop), 1u);
}

TEST(SampleCheck, LogsOncePerReasonThenAtMostEveryFiveSeconds) {
  Logged log;
  SampleCheck c(rules(true), log.sink());
  const std::int64_t s = 1000000000LL;
  ASSERT_TRUE(c.begin("a", 0).accept(0));
  c.begin("b", 1).accept(1 * s);
  ASSERT_EQ(log.lines.size(), 1u);
  EXPECT_NE(log.lines[0].find("wrong_loop"), std::string::npos) << log.lines[0];
  EXPECT_NE(log.lines[0].find("loop 'b'"), std::string::npos) << log.lines[0];
  for (int i = 0; i < 10; ++i) c.begin("b", 1).accept(2 * s);
  EXPECT_EQ(log.lines.size(), 1u);
  c.begin("a", 0).accept(2 * s);  // another reason: logged at once
  ASSERT_EQ(log.lines.size(), 2u);
  EXPECT_NE(log.lines[1].find("stale_k"), std::string::npos);
  c.begin("b", 1).accept(6 * s + 1);
  ASSERT_EQ(log.lines.size(), 3u);
  EXPECT_NE(log.lines[2].find("11 more"), std::string::npos) << log.lines[2];
  EXPECT_NE(log.lines[2].find("12 in all"), std::string::npos) << log.lines[2];
  c.begin("b", 1).accept(7 * s);
  EXPECT_EQ(log.lines.size(), 3u);
  c.report_pending();
  ASSERT_EQ(log.lines.size(), 4u);
  EXPECT_NE(log.lines[3].find("1 more state samples (wrong_loop), 13 in all"), std::string::npos) << log.lines[3];
  c.report_pending();
  EXPECT_EQ(log.lines.size(), 4u);
  EXPECT_EQ(c.count(Reject::WrongLoop), 13u);
}

TEST(SampleCheck, DetailRoundTrip) {
  SampleCheck a(rules(true), [](const std::string&) {});
  SampleRules rb = rules(true);
  rb.topic = "heartbeat";
  rb.check_k = false;
  SampleCheck b(rb, [](const std::string&) {});
  EXPECT_EQ(rejection_detail({&a, &b}), "");
  a.begin("x", 0).accept(0);
  a.begin("x", 0).accept(0);
  a.begin("a", 5).accept(0);
  b.begin("y").accept(0);
  const std::string d = rejection_detail({&a, &b});
  EXPECT_EQ(d, "rejected heartbeat.wrong_loop=1 state.future_k=1 state.wrong_loop=2");
  const RejectTable t = parse_rejections(d);
  EXPECT_EQ(t.size(), 3u);
  EXPECT_EQ(t.at("state.wrong_loop"), 2u);
  EXPECT_EQ(t.at("state.future_k"), 1u);
  EXPECT_EQ(t.at("heartbeat.wrong_loop"), 1u);
  // Embedded in other text (the bridge's counters), and absent.
  EXPECT_EQ(parse_rejections("frames 10 | " + d + " trailing words").size(), 3u);
  EXPECT_TRUE(parse_rejections("").empty());
  EXPECT_TRUE(parse_rejections("nothing rejected here").empty());
  EXPECT_TRUE(parse_rejections("unrejected a.b=1").empty());
}

TEST(SampleRulesFor, LastKPerTopicAndMode) {
  Scenario s;
  s.clock.mode = ClockMode::Realtime;
  s.clock.period = 0.01;
  s.clock.duration = 5.0;
  s.clock.state_rate_factor = 2.0;
  LoopConfig loop;
  loop.name = "qbot";
  const SampleRules st = sample_rules(s.clock, loop.name, "state");
  EXPECT_FALSE(st.lockstep);
  EXPECT_EQ(st.last_k, 1000u);
  EXPECT_TRUE(st.strict);
  EXPECT_EQ(st.loop, "qbot");
  EXPECT_EQ(sample_rules(s.clock, loop.name, "measurement").last_k, 500u);
  EXPECT_FALSE(sample_rules(s.clock, loop.name, "input").strict);
  EXPECT_FALSE(sample_rules(s.clock, loop.name, "heartbeat").check_k);
  EXPECT_FALSE(sample_rules(s.clock, loop.name, "uplink_stats").check_k);
  EXPECT_TRUE(sample_rules(s.clock, loop.name, "telemetry").check_k);
  s.clock.mode = ClockMode::Lockstep;
  EXPECT_TRUE(sample_rules(s.clock, loop.name, "state").lockstep);
  EXPECT_EQ(sample_rules(s.clock, loop.name, "state").last_k, 500u);
}

TEST(FirstNonFinite, NamesTheQuantity) {
  const double v = 1.0, bad = kNaN;
  const std::vector<double> th{0.1, kInf};
  EXPECT_EQ(first_non_finite({{"v", &v, 1}, {"theta_hat", th.data(), 1}}), "");
  EXPECT_EQ(first_non_finite({{"v", &bad, 1}, {"theta_hat", th.data(), 2}}), "v = nan");
  EXPECT_EQ(first_non_finite({{"v", &v, 1}, {"theta_hat", th.data(), 2}}), "theta_hat[1] = inf");
  EXPECT_EQ(format_values(th.data(), 2), "[0.10000000000000001, inf]");
}

}  // namespace
}  // namespace ncs
