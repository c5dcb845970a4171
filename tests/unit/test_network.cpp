// Channel: pass-through, whole-period delay, jitter/reordering, Bernoulli and Gilbert-Elliott loss,
// send-on-change, counters, errors.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include "channel/network.hpp"

namespace ncs {
namespace {

using ::testing::HasSubstr;

constexpr double kT = 0.01;  // sampling period [s]

QuantizerConfig log_cfg(long max_level = 0) {
  QuantizerConfig c;
  c.kind = QuantizerKind::Logarithmic;
  c.delta = 0.06;
  c.y_min = 0.04;
  c.max_level = max_level;
  return c;
}

std::vector<Eigen::VectorXd> random_signal(int dim, std::size_t n, std::uint64_t seed, double scale = 3.0) {
  std::mt19937_64 g(seed);
  std::normal_distribution<double> d(0.0, scale);
  std::vector<Eigen::VectorXd> ys(n, Eigen::VectorXd(dim));
  for (auto& y : ys)
    for (int i = 0; i < dim; ++i) y[i] = d(g);
  return ys;
}

std::vector<Eigen::VectorXd> slow_signal(int dim, std::size_t n, double amplitude = 1.0) {  // 2 periods in n samples
  std::vector<Eigen::VectorXd> ys(n, Eigen::VectorXd(dim));
  for (std::size_t k = 0; k < n; ++k)
    for (int i = 0; i < dim; ++i)
      ys[k][i] = amplitude * (0.5 + std::sin(2 * M_PI * 2.0 * static_cast<double>(k) / static_cast<double>(n) + i));
  return ys;
}

std::vector<bool> drop_pattern(const NetworkConfig& net, std::size_t n) {
  ChannelEncoder enc(QuantizerConfig{}, net, 1);
  std::vector<bool> drops(n);
  for (std::size_t k = 0; k < n; ++k) drops[k] = enc.encode(k, Eigen::VectorXd::Constant(1, 1.0)).dropped;
  EXPECT_EQ(enc.counters().drops, static_cast<std::uint64_t>(std::count(drops.begin(), drops.end(), true)));
  return drops;
}

double mean_burst_length(const std::vector<bool>& drops) {
  std::size_t bursts = 0, dropped = 0;
  for (std::size_t k = 0; k < drops.size(); ++k) {
    if (!drops[k]) continue;
    ++dropped;
    if (k == 0 || !drops[k - 1]) ++bursts;
  }
  return bursts ? static_cast<double>(dropped) / static_cast<double>(bursts) : 0.0;
}

double rate(const std::vector<bool>& drops) {
  return static_cast<double>(std::count(drops.begin(), drops.end(), true)) / static_cast<double>(drops.size());
}

// --------------------------------------------------------------------------------------------------------------
// Loss models: Bernoulli with loss probability p; Gilbert-Elliott with its two transition probabilities.
NetworkConfig bernoulli(double p) {
  NetworkConfig net;
  net.loss = LossModel::Bernoulli;
  net.loss_probability = p;
  return net;
}
NetworkConfig gilbert_elliott(double p_good_to_bad, double p_bad_to_good) {
  NetworkConfig net;
  net.loss = LossModel::GilbertElliott;
  net.p_good_to_bad = p_good_to_bad;
  net.p_bad_to_good = p_bad_to_good;
  return net;
}

TEST(ChannelLockstep, IdentityPassThroughWithKindNone) {
  LockstepLink link(QuantizerConfig{}, NetworkConfig{}, 3, kT, Eigen::VectorXd::Zero(3));
  const auto ys = random_signal(3, 2000, 1);
  for (std::size_t k = 0; k < ys.size(); ++k) {
    const Delivery d = link.step(k, ys[k]);
    ASSERT_EQ(d.value, ys[k]) << k;
    EXPECT_TRUE(d.fresh);
    EXPECT_FALSE(d.held);
    EXPECT_FALSE(d.initial);
    EXPECT_EQ(d.k, k);
    EXPECT_EQ(d.source_k, k);
    EXPECT_EQ(d.bits, 3U * 64U);
  }
  EXPECT_EQ(link.counters().holds, 0U);
  EXPECT_EQ(link.counters().bits_sent, link.counters().raw_bits);
}

TEST(ChannelLockstep, ZeroDelayDeliversTheQuantizedSample) {
  for (QuantizerKind kind : {QuantizerKind::Logarithmic, QuantizerKind::Hysteresis}) {
    QuantizerConfig qc = log_cfg();
    qc.kind = kind;
    LockstepLink link(qc, NetworkConfig{}, 2, kT, Eigen::VectorXd::Zero(2));
    std::vector<Quantizer> ref(2, Quantizer(qc));  // each component has its own (stateful) quantizer
    const auto ys = random_signal(2, 5000, 2);
    for (std::size_t k = 0; k < ys.size(); ++k) {
      const Delivery d = link.step(k, ys[k]);
      ASSERT_TRUE(d.fresh);
      ASSERT_EQ(d.source_k, k);
      for (int i = 0; i < 2; ++i) {
        const QuantizedValue q = ref[static_cast<std::size_t>(i)](ys[k][i]);
        ASSERT_EQ(d.value[i], q.value) << to_string(kind) << " k=" << k;
        EXPECT_EQ(d.sign[static_cast<std::size_t>(i)], q.sign);
        EXPECT_EQ(d.level[static_cast<std::size_t>(i)], q.level);
      }
    }
  }
}

TEST(ChannelLockstep, WholePeriodDelayShiftsAndHoldsTheInitialValue) {
  const Eigen::Vector2d initial(7.0, -7.0);
  for (const auto& [delay, steps] : std::vector<std::pair<double, std::uint64_t>>{{0.03, 3}, {0.024, 2}, {0.0, 0}}) {
    NetworkConfig net;
    net.delay = delay;
    LockstepLink link(QuantizerConfig{}, net, 2, kT, initial);
    EXPECT_EQ(link.delay_steps(), steps);
    const auto ys = random_signal(2, 300, 3);
    const std::uint64_t k0 = 100;  // the first step need not be 0
    for (std::uint64_t j = 0; j < ys.size(); ++j) {
      const Delivery d = link.step(k0 + j, ys[j]);
      if (j < steps) {
        EXPECT_TRUE(d.held) << j;
        EXPECT_TRUE(d.initial) << j;
        EXPECT_FALSE(d.fresh) << j;
        EXPECT_EQ(d.value, Eigen::VectorXd(initial)) << j;
      } else {
        ASSERT_TRUE(d.fresh) << "delay " << delay << " j=" << j;
        EXPECT_EQ(d.source_k, k0 + j - steps);
        EXPECT_EQ(d.value, ys[j - steps]);
      }
    }
    EXPECT_EQ(link.counters().holds, steps);
  }
}

TEST(ChannelLockstep, JitterReordersAndOlderArrivalsAreDiscarded) {
  NetworkConfig net;
  net.delay = 0.01;
  net.jitter = 0.05;  // per-packet delay rounds to 1..6 periods
  LockstepLink link(QuantizerConfig{}, net, 1, kT, Eigen::VectorXd::Zero(1));
  const auto ys = random_signal(1, 20000, 4);
  std::uint64_t last_source = 0, fresh = 0;
  bool any = false;
  for (std::uint64_t k = 0; k < ys.size(); ++k) {
    const Delivery d = link.step(k, ys[k]);
    if (d.initial) continue;
    ASSERT_TRUE(!any || d.source_k >= last_source) << "the held sample went back in time at k=" << k;
    ASSERT_LE(d.source_k + 1, k) << k;  // at least one period late
    ASSERT_GE(d.source_k + 6, k) << k;  // at most 6 periods late
    EXPECT_EQ(d.value, ys[d.source_k]);
    if (d.fresh) {
      EXPECT_TRUE(!any || d.source_k > last_source);
      ++fresh;
    }
    any = true;
    last_source = d.source_k;
  }
  const ChannelCounters& c = link.counters();
  EXPECT_GT(c.discarded, 1000U);  // reordering happened and stale packets were dropped at the receiver
  EXPECT_EQ(fresh + c.holds, c.samples);
  EXPECT_EQ(c.drops, 0U);
}

// --------------------------------------------------------------------------------------------------------------
TEST(ChannelLoss, BernoulliRateWithinToleranceAndSeedDeterminesTheSequence) {
  NetworkConfig net = bernoulli(0.2);
  net.seed = 42;
  const std::size_t n = 100000;
  const auto a = drop_pattern(net, n);
  const double sigma = std::sqrt(0.2 * 0.8 / static_cast<double>(n));
  EXPECT_NEAR(rate(a), 0.2, 5 * sigma);
  EXPECT_EQ(drop_pattern(net, n), a);  // same seed, same sequence
  net.seed = 43;
  EXPECT_NE(drop_pattern(net, n), a);
  net.loss_probability = 0.0;
  EXPECT_EQ(rate(drop_pattern(net, n)), 0.0);
  net.loss_probability = 1.0;
  EXPECT_EQ(rate(drop_pattern(net, n)), 1.0);
}

TEST(ChannelLoss, ReceiverHoldsTheLastValueWhenAPacketIsDropped) {
  NetworkConfig net = bernoulli(0.3);
  LockstepLink link(QuantizerConfig{}, net, 2, kT, Eigen::Vector2d(1.0, 2.0));
  const auto ys = random_signal(2, 5000, 5);
  Eigen::VectorXd last = Eigen::Vector2d(1.0, 2.0);
  std::uint64_t drops = 0;
  for (std::uint64_t k = 0; k < ys.size(); ++k) {
    const Delivery d = link.step(k, ys[k]);
    EXPECT_EQ(d.fresh, !d.dropped);
    if (d.dropped) {
      ++drops;
      EXPECT_TRUE(d.held);
      EXPECT_EQ(d.value, last);
    } else {
      EXPECT_EQ(d.value, ys[k]);
    }
    last = d.value;
  }
  EXPECT_EQ(link.counters().drops, drops);
  EXPECT_EQ(link.counters().holds, drops);
}

TEST(ChannelLoss, GilbertElliottMatchesStationaryRateAndIsBursty) {
  NetworkConfig net = gilbert_elliott(0.05, 0.25);
  net.loss_good = 0.01;
  net.loss_bad = 0.8;
  net.seed = 7;
  const std::size_t n = 100000;
  const double pi_bad = net.p_good_to_bad / (net.p_good_to_bad + net.p_bad_to_good);
  const double expected = pi_bad * net.loss_bad + (1 - pi_bad) * net.loss_good;  // 0.141667
  // Correlated samples: the standard deviation of the mean is about 0.0025 here; allow 5 of them.
  EXPECT_NEAR(rate(drop_pattern(net, n)), expected, 0.0125);

  // Loss exactly in the bad state: bursts are the bad sojourns, geometric with mean 1/p_bad_to_good = 4.
  net.loss_good = 0.0;
  net.loss_bad = 1.0;
  const auto ge = drop_pattern(net, n);
  EXPECT_NEAR(rate(ge), pi_bad, 0.015);
  EXPECT_NEAR(mean_burst_length(ge), 1.0 / net.p_bad_to_good, 0.25);
  // Bernoulli with the same rate has mean burst 1/(1-p) = 1.2.
  NetworkConfig bern;
  bern.loss = LossModel::Bernoulli;
  bern.loss_probability = pi_bad;
  const double bern_burst = mean_burst_length(drop_pattern(bern, n));
  EXPECT_NEAR(bern_burst, 1.0 / (1.0 - pi_bad), 0.05);
  EXPECT_GT(mean_burst_length(ge), 2.5 * bern_burst);
}

// --------------------------------------------------------------------------------------------------------------
TEST(ChannelSendOnChange, FewerTransmissionsAndReceiverHoldsTheLastTransmitted) {
  const auto ys = slow_signal(2, 20000);
  NetworkConfig periodic;
  NetworkConfig soc;
  soc.send_on_change = true;
  LockstepLink a(log_cfg(), periodic, 2, kT, Eigen::VectorXd::Zero(2));
  LockstepLink b(log_cfg(), soc, 2, kT, Eigen::VectorXd::Zero(2));
  Eigen::VectorXd last_transmitted;
  for (std::uint64_t k = 0; k < ys.size(); ++k) {
    const Delivery da = a.step(k, ys[k]);
    const Delivery db = b.step(k, ys[k]);
    if (db.transmitted) last_transmitted = db.value;
    ASSERT_EQ(db.value, last_transmitted) << k;
    EXPECT_EQ(db.value, da.value) << k;  // without loss nothing is lost by not resending an unchanged symbol
    EXPECT_EQ(db.fresh, db.transmitted);
  }
  EXPECT_EQ(a.counters().transmissions, ys.size());
  EXPECT_LT(10 * b.counters().transmissions, ys.size());
  EXPECT_GT(b.counters().transmissions, 100U);
  EXPECT_EQ(b.counters().holds, ys.size() - b.counters().transmissions);
  EXPECT_LT(b.counters().bits_sent, a.counters().bits_sent / 10);
}

TEST(ChannelSendOnChange, WithLossTheReceiverHoldsTheLastDeliveredTransmission) {
  NetworkConfig net;
  net.send_on_change = true;
  net.loss = LossModel::Bernoulli;
  net.loss_probability = 0.3;
  LockstepLink link(log_cfg(), net, 2, kT, Eigen::VectorXd::Zero(2));
  Eigen::VectorXd last_delivered = Eigen::VectorXd::Zero(2);
  const auto ys = slow_signal(2, 20000);
  for (std::uint64_t k = 0; k < ys.size(); ++k) {
    const Delivery d = link.step(k, ys[k]);
    EXPECT_FALSE(d.dropped && !d.transmitted);
    if (d.transmitted && !d.dropped) last_delivered = d.value;
    ASSERT_EQ(d.value, last_delivered) << k;
  }
  EXPECT_GT(link.counters().drops, 0U);
}

// The loss stream is drawn once per sample, so suppressing samples does not change the fate of the others.
TEST(ChannelSendOnChange, DoesNotChangeTheLossPatternOfTransmittedSamples) {
  NetworkConfig net = gilbert_elliott(0.1, 0.3);
  net.jitter = 0.02;
  ChannelEncoder periodic(log_cfg(), net, 1);
  net.send_on_change = true;
  ChannelEncoder soc(log_cfg(), net, 1);
  const auto ys = slow_signal(1, 20000);
  for (std::uint64_t k = 0; k < ys.size(); ++k) {
    const Packet p = periodic.encode(k, ys[k]);
    const Packet s = soc.encode(k, ys[k]);
    EXPECT_EQ(s.delay, p.delay);
    if (s.transmitted) {
      EXPECT_EQ(s.dropped, p.dropped) << k;
    }
  }
}

// --------------------------------------------------------------------------------------------------------------
// send_on_change_refresh: a constant value goes again every refresh seconds, so a lost first packet
// does not leave the receiver on its initial value for the rest of the run.
TEST(ChannelSendOnChange, RefreshResendsAConstantValueAndRecoversFromALoss) {
  NetworkConfig net;
  net.send_on_change = true;
  net.send_on_change_refresh = 1.0;  // 100 samples at 10 ms
  LockstepLink link(log_cfg(), net, 1, kT, Eigen::VectorXd::Zero(1));
  std::vector<std::uint64_t> sent;
  for (std::uint64_t k = 0; k < 1000; ++k)
    if (link.step(k, Eigen::VectorXd::Constant(1, 0.5)).transmitted) sent.push_back(k);
  EXPECT_EQ(sent, (std::vector<std::uint64_t>{0, 100, 200, 300, 400, 500, 600, 700, 800, 900}));
  net.send_on_change_refresh = 0.0;  // never: one transmission
  LockstepLink never(log_cfg(), net, 1, kT, Eigen::VectorXd::Zero(1));
  for (std::uint64_t k = 0; k < 1000; ++k) never.step(k, Eigen::VectorXd::Constant(1, 0.5));
  EXPECT_EQ(never.counters().transmissions, 1u);

  // A seed whose first packet is lost (Bernoulli 0.5).
  net.loss = LossModel::Bernoulli;
  net.loss_probability = 0.5;
  for (net.seed = 1; ChannelEncoder(log_cfg(), net, 1).encode(0, Eigen::VectorXd::Constant(1, 0.5)).dropped == false;
       ++net.seed) {
  }
  for (const double refresh : {0.0, 1.0}) {
    net.send_on_change_refresh = refresh;
    LockstepLink l(log_cfg(), net, 1, kT, Eigen::VectorXd::Zero(1));
    Delivery d;
    for (std::uint64_t k = 0; k < 2000; ++k) d = l.step(k, Eigen::VectorXd::Constant(1, 0.5));
    if (refresh == 0.0) {
      EXPECT_TRUE(d.initial) << "without refresh the receiver keeps its initial value";
    } else {
      EXPECT_FALSE(d.initial);
      EXPECT_NEAR(d.value[0], 0.5, 0.06 * 0.5);
    }
  }
}

// On a shared medium the packet arrives round((delay + medium delay) / T) steps after its sample,
// and a packet the medium dropped never arrives.
TEST(ChannelLockstep, MediumDelayAddsWholePeriodsAndAMediumDropIsAHold) {
  NetworkConfig net;
  net.delay = 0.002;
  LockstepLink link(QuantizerConfig{}, net, 1, kT, Eigen::VectorXd::Zero(1));
  ASSERT_TRUE(link.offer(0, Eigen::VectorXd::Constant(1, 1.0)).transmitted);
  link.outcome(0, true, 0.0135);  // 2 ms + 13.5 ms = 1.55 periods: step 2
  EXPECT_TRUE(link.deliver(0).held);
  link.offer(1, Eigen::VectorXd::Constant(1, 2.0));
  link.outcome(1, false, 0.0);  // dropped by the medium
  EXPECT_TRUE(link.deliver(1).held);
  link.offer(2, Eigen::VectorXd::Constant(1, 3.0));
  const Delivery d2 = link.deliver(2);  // sample 2 still on the medium
  EXPECT_TRUE(d2.fresh);
  EXPECT_EQ(d2.source_k, 0u);
  EXPECT_EQ(d2.value[0], 1.0);
  link.outcome(2, true, 0.001);
  link.offer(3, Eigen::VectorXd::Constant(1, 4.0));
  const Delivery d3 = link.deliver(3);  // sample 2 arrived at step 2 + 0 but is delivered now (its outcome came late)
  EXPECT_EQ(d3.source_k, 2u);
  EXPECT_THROW(link.outcome(7, true, 0.0), std::invalid_argument);
  EXPECT_THROW(link.deliver(2), std::invalid_argument);
}

TEST(ChannelCounters, AddUp) {
  NetworkConfig net;
  net.delay = 0.02;
  net.loss = LossModel::Bernoulli;
  net.loss_probability = 0.1;
  net.send_on_change = true;
  const int dim = 2;
  LockstepLink link(log_cfg(15), net, dim, kT, Eigen::VectorXd::Zero(dim));  // 31 symbols: 5 bits per component
  const auto ys = slow_signal(dim, 20000, 40.0);                             // saturates (y_15 is about 0.21)
  std::uint64_t bits = 0, transmitted = 0, dropped = 0, saturated = 0, not_fresh = 0, sat_components = 0;
  Quantizer ref(log_cfg(15));
  for (std::uint64_t k = 0; k < ys.size(); ++k) {
    const Delivery d = link.step(k, ys[k]);
    bits += d.bits;
    transmitted += d.transmitted;
    dropped += d.dropped;
    saturated += d.saturated;
    not_fresh += !d.fresh;
    for (int i = 0; i < dim; ++i) sat_components += ref(ys[k][i]).saturated;
    EXPECT_EQ(d.bits, d.transmitted ? 5U * dim : 0U);
  }
  const ChannelCounters& c = link.counters();
  EXPECT_EQ(c.samples, ys.size());
  EXPECT_EQ(c.raw_bits, 64U * dim * ys.size());
  EXPECT_EQ(c.bits_sent, bits);
  EXPECT_EQ(c.bits_sent, 5U * dim * c.transmissions);
  EXPECT_EQ(c.transmissions, transmitted);
  EXPECT_EQ(c.drops, dropped);
  EXPECT_EQ(c.holds, not_fresh);
  EXPECT_EQ(c.saturations, saturated);
  EXPECT_EQ(c.saturated_components, sat_components);
  EXPECT_GT(c.saturations, ys.size() / 4);
  EXPECT_LT(c.bits_sent, c.raw_bits / 10);
  EXPECT_EQ(link.encoder().counters().samples, c.samples);
}

TEST(ChannelEncoder, SameSeedSamePacketsAndResetReplays) {
  NetworkConfig net = gilbert_elliott(0.2, 0.4);
  net.jitter = 0.01;
  net.seed = 99;
  ChannelEncoder a(log_cfg(), net, 3), b(log_cfg(), net, 3);
  const auto ys = random_signal(3, 3000, 6);
  std::vector<Packet> first;
  for (std::uint64_t k = 0; k < ys.size(); ++k) {
    const Packet p = a.encode(k, ys[k]), q = b.encode(k, ys[k]);
    ASSERT_EQ(p.dropped, q.dropped);
    ASSERT_EQ(p.delay, q.delay);
    ASSERT_EQ(p.value, q.value);
    EXPECT_GE(p.delay, 0.0);
    EXPECT_LE(p.delay, 0.01);
    first.push_back(p);
  }
  a.reset();
  EXPECT_EQ(a.counters().samples, 0U);
  for (std::uint64_t k = 0; k < ys.size(); ++k) {
    const Packet p = a.encode(k, ys[k]);
    ASSERT_EQ(p.dropped, first[k].dropped);
    ASSERT_EQ(p.delay, first[k].delay);
  }
}

// --------------------------------------------------------------------------------------------------------------
std::string what(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "(no exception)";
}

TEST(ChannelErrors, DimensionMismatchThrowsWithAClearMessage) {
  ChannelEncoder enc(log_cfg(), NetworkConfig{}, 2);
  EXPECT_EQ(what([&] { enc.encode(0, Eigen::VectorXd::Zero(3)); }), "channel input: expected 2 component(s), got 3");
  LockstepLink link(log_cfg(), NetworkConfig{}, 2, kT, Eigen::VectorXd::Zero(2));
  EXPECT_EQ(what([&] { link.step(0, Eigen::VectorXd::Zero(1)); }), "channel input: expected 2 component(s), got 1");
  EXPECT_THAT(what([] { LockstepLink(log_cfg(), NetworkConfig{}, 2, kT, Eigen::VectorXd::Zero(3)); }),
              HasSubstr("initial: expected 2 component(s), got 3"));
  EXPECT_THAT(what([] { ChannelEncoder(log_cfg(), NetworkConfig{}, 0); }), HasSubstr("dim: expected"));
}

TEST(ChannelErrors, BadConfigurationNamesTheField) {
  auto msg = [](const std::function<void(NetworkConfig&)>& edit) {
    NetworkConfig n;
    edit(n);
    return what([&] { validate(n); });
  };
  EXPECT_EQ(msg([](NetworkConfig&) {}), "(no exception)");
  EXPECT_THAT(msg([](NetworkConfig& n) { n.delay = -0.1; }), HasSubstr("delay: expected"));
  EXPECT_THAT(msg([](NetworkConfig& n) { n.jitter = std::nan(""); }), HasSubstr("jitter: expected"));
  EXPECT_THAT(msg([](NetworkConfig& n) { n.loss_probability = 1.5; }),
              HasSubstr("loss_probability: expected a probability in [0, 1], got 1.5"));
  EXPECT_THAT(msg([](NetworkConfig& n) { n.p_good_to_bad = -1; }), HasSubstr("p_good_to_bad:"));
  EXPECT_THAT(msg([](NetworkConfig& n) { n.p_bad_to_good = 2; }), HasSubstr("p_bad_to_good:"));
  EXPECT_THAT(msg([](NetworkConfig& n) { n.loss_good = 2; }), HasSubstr("loss_good:"));
  EXPECT_THAT(msg([](NetworkConfig& n) { n.loss_bad = -2; }), HasSubstr("loss_bad:"));
  EXPECT_THAT(what([] { LockstepLink(log_cfg(), NetworkConfig{}, 1, 0.0, Eigen::VectorXd::Zero(1)); }),
              HasSubstr("period: expected"));
  EXPECT_THAT(what([] {
                QuantizerConfig q = log_cfg();
                q.delta = 2;
                ChannelEncoder(q, NetworkConfig{}, 1);
              }),
              HasSubstr("delta: expected"));
  for (auto m : {LossModel::None, LossModel::Bernoulli, LossModel::GilbertElliott})
    EXPECT_EQ(parse_loss_model(to_string(m)), m);
  EXPECT_THAT(what([] { parse_loss_model("gilbert"); }),
              HasSubstr("loss: expected one of none, bernoulli, gilbert-elliott, got \"gilbert\""));
  LockstepLink link(log_cfg(), NetworkConfig{}, 1, kT, Eigen::VectorXd::Zero(1));
  link.step(5, Eigen::VectorXd::Zero(1));
  EXPECT_EQ(what([&] { link.step(5, Eigen::VectorXd::Zero(1)); }), "step: expected k > 5, got 5");
}

}  // namespace
}  // namespace ncs
