// The middleware layer in one process: the loopback participant's transport and QoS as
// docs/TOPICS.md states them, the installed XML profile, and a typed round trip.
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <thread>
#include <vector>

#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/rtps/transport/UDPv4TransportDescriptor.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include "common/dds_contract.hpp"
#include "common/dds_participant.hpp"

namespace fdds = eprosima::fastdds::dds;
using ncs::dds::Participant;
using ncs::dds::ReaderRole;
using ncs::dds::TopicClass;

namespace {
ncs::Scenario scenario(ncs::ClockMode mode) {
  ncs::Scenario s;
  s.name = "dds-layer-test";
  s.clock.mode = mode;
  s.clock.period = 0.01;
  return s;
}
int test_domain() { return 100 + static_cast<int>(getpid() % 100); }  // a domain of its own per run
}  // namespace

TEST(DdsLayer, LoopbackParticipantIsRestrictedToLocalhost) {
  const auto s = scenario(ncs::ClockMode::Lockstep);
  Participant p(s, test_domain(), "test");
  fdds::DomainParticipantQos q;
  ASSERT_EQ(p.raw()->get_qos(q), ReturnCode_t::RETCODE_OK);
  EXPECT_FALSE(q.transport().use_builtin_transports);
  bool udp_found = false;
  for (const auto& t : q.transport().user_transports) {
    auto udp = std::dynamic_pointer_cast<eprosima::fastdds::rtps::UDPv4TransportDescriptor>(t);
    if (!udp) continue;
    udp_found = true;
    ASSERT_EQ(udp->interfaceWhiteList.size(), 1u);
    EXPECT_EQ(udp->interfaceWhiteList[0], "127.0.0.1");
    EXPECT_GE(udp->maxInitialPeersRange, 32u);
  }
  EXPECT_TRUE(udp_found);
  EXPECT_TRUE(q.wire_protocol().builtin.metatrafficMulticastLocatorList.empty());
}

TEST(DdsLayer, QosClassesFollowTheClockMode) {
  const auto lock = scenario(ncs::ClockMode::Lockstep);
  const auto rt = scenario(ncs::ClockMode::Realtime);
  Participant pl(lock, test_domain(), "lockstep");
  Participant pr(rt, test_domain(), "realtime");
  EXPECT_EQ(pl.writer_qos(TopicClass::Sample).history().kind, fdds::KEEP_ALL_HISTORY_QOS);
  EXPECT_EQ(pl.writer_qos(TopicClass::Sample).reliability().kind, fdds::RELIABLE_RELIABILITY_QOS);
  EXPECT_EQ(pr.writer_qos(TopicClass::Sample).history().kind, fdds::KEEP_LAST_HISTORY_QOS);
  EXPECT_EQ(pr.reader_qos(TopicClass::Sample).deadline().period, eprosima::fastrtps::Duration_t(0.03));
  EXPECT_EQ(pr.writer_qos(TopicClass::Sample).deadline().period, eprosima::fastrtps::Duration_t(0.03));
  EXPECT_EQ(pl.writer_qos(TopicClass::Status).durability().kind, fdds::TRANSIENT_LOCAL_DURABILITY_QOS);
  EXPECT_EQ(pl.writer_qos(TopicClass::Status).history().depth, 1);
  EXPECT_LT(pl.writer_qos(TopicClass::Sample).liveliness().lease_duration, eprosima::fastrtps::Duration_t(10));
  // Real time: the control path reads the latest value best-effort, the recorder everything.
  EXPECT_EQ(pr.reader_qos(TopicClass::Sample).history().depth, 1);
  EXPECT_EQ(pr.reader_qos(TopicClass::Sample).reliability().kind, fdds::BEST_EFFORT_RELIABILITY_QOS);
  EXPECT_EQ(pr.reader_qos(TopicClass::Sample, ReaderRole::Record).history().depth, 64);
  EXPECT_EQ(pr.reader_qos(TopicClass::Sample, ReaderRole::Record).reliability().kind, fdds::RELIABLE_RELIABILITY_QOS);
  EXPECT_EQ(pl.reader_qos(TopicClass::Sample).history().kind, fdds::KEEP_ALL_HISTORY_QOS);
  // Lockstep control readers: best-effort on the loopback transport (a sequential ring cannot be
  // overrun), reliable across hosts or when asked; the recorder's readers always reliable.
  EXPECT_EQ(pl.reader_qos(TopicClass::Sample).reliability().kind, fdds::BEST_EFFORT_RELIABILITY_QOS);
  EXPECT_EQ(pl.reader_qos(TopicClass::Sample, ReaderRole::Record).reliability().kind, fdds::RELIABLE_RELIABILITY_QOS);
  EXPECT_EQ(pl.reader_qos(TopicClass::Status).reliability().kind, fdds::RELIABLE_RELIABILITY_QOS);
  auto udp = lock;
  udp.dds.transport = ncs::Transport::Udp;
  EXPECT_FALSE(ncs::dds::lockstep_best_effort(udp));
  auto asked = lock;
  asked.dds.lockstep_control = "reliable";
  EXPECT_FALSE(ncs::dds::lockstep_best_effort(asked));
  asked.dds.lockstep_control = "best-effort";
  udp.dds.lockstep_control = "best-effort";
  EXPECT_TRUE(ncs::dds::lockstep_best_effort(udp));
  EXPECT_EQ(ncs::dds::reader_qos(asked, TopicClass::Sample).reliability().kind, fdds::BEST_EFFORT_RELIABILITY_QOS);
  asked.dds.lockstep_control = "reliable";
  EXPECT_EQ(ncs::dds::reader_qos(asked, TopicClass::Sample).reliability().kind, fdds::RELIABLE_RELIABILITY_QOS);
}

TEST(DdsLayer, TypedRoundTripCarriesTheHeader) {
  const auto s = scenario(ncs::ClockMode::Lockstep);
  Participant a(s, test_domain(), "a"), b(s, test_domain(), "b");
  std::mutex m;
  std::vector<ncs::msg::Measurement> got;
  auto r =
      b.reader<ncs::msg::Measurement>("ncs/test/measurement", TopicClass::Sample, [&](const ncs::msg::Measurement& x) {
        std::lock_guard<std::mutex> lock(m);
        got.push_back(x);
      });
  auto w = a.writer<ncs::msg::Measurement>("ncs/test/measurement", TopicClass::Sample);
  for (int i = 0; i < 500 && (w->matched() < 1 || r->status.matched < 1); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  ASSERT_GE(w->matched(), 1) << "writer and reader did not match over the loopback transport";
  for (std::uint64_t k = 0; k < 20; ++k) {
    ncs::msg::Measurement x;
    x.header().loop("test");
    x.header().k(k);
    x.header().t(0.01 * static_cast<double>(k));
    x.header().sensor_stamp_ns(ncs::dds::monotonic_ns());
    x.y({1.0 * static_cast<double>(k), -2.5});
    w->publish(x);
  }
  for (int i = 0; i < 500; ++i) {
    {
      std::lock_guard<std::mutex> lock(m);
      if (got.size() == 20) break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  std::lock_guard<std::mutex> lock(m);
  ASSERT_EQ(got.size(), 20u);  // reliable, lossless, in order
  for (std::uint64_t k = 0; k < 20; ++k) {
    EXPECT_EQ(got[k].header().k(), k);
    EXPECT_EQ(got[k].y()[0], static_cast<double>(k));
    EXPECT_GE(got[k].header().send_stamp_ns(), got[k].header().sensor_stamp_ns());
  }
}

TEST(DdsLayer, InstalledProfileLoadsAndIsLoopbackOnly) {
  auto* f = fdds::DomainParticipantFactory::get_instance();
  ASSERT_EQ(f->load_XML_profiles_file(NCS_PROFILE_FILE), ReturnCode_t::RETCODE_OK);
  fdds::DomainParticipantQos q;
  ASSERT_EQ(f->get_participant_qos_from_profile("ncs_loopback", q), ReturnCode_t::RETCODE_OK);
  EXPECT_FALSE(q.transport().use_builtin_transports);
  EXPECT_EQ(q.transport().user_transports.size(), 2u);
  EXPECT_TRUE(q.wire_protocol().builtin.metatrafficMulticastLocatorList.empty());
}

TEST(DdsLayer, BadDomainIsAClearError) {
  const auto s = scenario(ncs::ClockMode::Lockstep);
  try {
    Participant p(s, 500, "bad");
    FAIL() << "domain 500 accepted";
  } catch (const ncs::dds::Error& e) {
    EXPECT_NE(std::string(e.what()).find("0..232"), std::string::npos);
  }
}

// Readiness asks whose writer a reader matched: a writer of another participant (an injector, a
// stray program) on the topic does not make the reader ready for its upstream unit; the upstream
// unit's own writer does, and one of this very participant counts as its own.
TEST(DdsLayer, ReaderReadinessNamesTheUpstreamWriter) {
  const auto s = scenario(ncs::ClockMode::Lockstep);
  const std::string topic = "ncs/test/command_q";
  Participant actuator(s, test_domain(), "ncs-actuator/test"), stray(s, test_domain(), "ncs-inject/test");
  auto r =
      actuator.reader<ncs::msg::QuantizedSignal>(topic, TopicClass::Sample, [](const ncs::msg::QuantizedSignal&) {});
  auto ws = stray.writer<ncs::msg::QuantizedSignal>(topic, TopicClass::Sample);
  const auto wait_for = [](const std::function<bool()>& cond) {
    for (int i = 0; i < 1000 && !cond(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
    return cond();
  };
  // Negative control: the count alone (what readiness used to be) says ready.
  ASSERT_TRUE(wait_for([&] {
    return r->status.matched >= 1 && actuator.matched_peer_of(r->status.writers, {"ncs-inject/"});
  })) << "the stray writer did not match, or its participant's name was not learnt from discovery";
  EXPECT_FALSE(actuator.matched_peer_of(r->status.writers, {"ncs-downlink/"}))
      << "a stray writer made the reader ready";
  {
    Participant downlink(s, test_domain(), "ncs-downlink/test");
    auto wd = downlink.writer<ncs::msg::QuantizedSignal>(topic, TopicClass::Sample);
    EXPECT_TRUE(wait_for([&] { return actuator.matched_peer_of(r->status.writers, {"ncs-downlink/"}); }));
  }
  // The upstream participant left: not ready any more.
  EXPECT_TRUE(wait_for([&] { return !actuator.matched_peer_of(r->status.writers, {"ncs-downlink/"}); }));
  auto own = actuator.writer<ncs::msg::QuantizedSignal>(topic, TopicClass::Sample);
  EXPECT_TRUE(wait_for([&] { return actuator.matched_peer_of(r->status.writers, {"ncs-actuator/"}); }));
}

// The runtime holds each process to the role/topic table: an endpoint the table does not give
// its role is refused when it is created (negative control: the same participant without the
// check creates it).
TEST(DdsLayer, EndpointsOutsideTheRoleTableAreRefused) {
  using ncs::dds::check_role_endpoint;
  EXPECT_NO_THROW(check_role_endpoint("sensor", "ncs/qbot/measurement", true));
  EXPECT_NO_THROW(check_role_endpoint("sensor", "ncs/qbot/state", false));
  EXPECT_NO_THROW(check_role_endpoint("sensor", "ncs/qbot/heartbeat", true));
  EXPECT_NO_THROW(check_role_endpoint("recorder", "ncs/qbot/uplink_stats", false));
  EXPECT_THROW(check_role_endpoint("sensor", "ncs/qbot/command", true), ncs::dds::Error);
  EXPECT_THROW(check_role_endpoint("sensor", "ncs/qbot/measurement", false), ncs::dds::Error);  // its own output
  EXPECT_THROW(check_role_endpoint("actuator", "ncs/qbot/state", false), ncs::dds::Error);

  const auto s = scenario(ncs::ClockMode::Lockstep);
  Participant open(s, test_domain(), "open");
  EXPECT_NE(open.writer<ncs::msg::Command>("ncs/qbot/command", TopicClass::Sample), nullptr);
  Participant p(s, test_domain(), "ncs-sensor/qbot");
  p.keep_endpoints_to([](const std::string& topic, bool writer) { check_role_endpoint("sensor", topic, writer); });
  EXPECT_NE(p.writer<ncs::msg::Measurement>("ncs/qbot/measurement", TopicClass::Sample), nullptr);
  try {
    p.writer<ncs::msg::Command>("ncs/qbot/command", TopicClass::Sample);
    FAIL() << "a sensor's writer of the command was created";
  } catch (const ncs::dds::Error& e) {
    EXPECT_NE(std::string(e.what()).find("ncs/qbot/command is not in the role/topic table"), std::string::npos)
        << e.what();
  }
}

// Every process of a loop writes the one instance of its heartbeat topic. A status reader that
// takes late (a WaitSet's thread, busy) still finds each writer's sample: the reader keeps more
// than the last one. Negative control: the same reader with KEEP_LAST 1 keeps only the last
// (the recorder lost the plant's DONE that way).
TEST(DdsLayer, StatusReaderKeepsEveryWritersSampleUntilTaken) {
  const auto s = scenario(ncs::ClockMode::Lockstep);
  Participant a(s, test_domain(), "writers"), b(s, test_domain(), "readers");
  std::vector<std::unique_ptr<ncs::dds::Writer<ncs::msg::Heartbeat>>> ws;
  for (int i = 0; i < 3; ++i) ws.push_back(a.writer<ncs::msg::Heartbeat>("ncs/status/heartbeat", TopicClass::Status));
  // The topic is b's once one of its own endpoints made it; the two readers under test are raw
  // ones that nobody takes from until every writer has published.
  auto probe = b.reader<ncs::msg::Heartbeat>("ncs/status/heartbeat", TopicClass::Status, [](const auto&) {});
  fdds::Subscriber* sub = b.raw()->create_subscriber(fdds::SUBSCRIBER_QOS_DEFAULT);
  ASSERT_NE(sub, nullptr);
  fdds::TopicDescription* topic = b.raw()->lookup_topicdescription("ncs/status/heartbeat");
  ASSERT_NE(topic, nullptr);
  fdds::DataReaderQos one = b.reader_qos(TopicClass::Status);
  one.history().depth = 1;
  fdds::DataReader* ours = sub->create_datareader(topic, b.reader_qos(TopicClass::Status));
  fdds::DataReader* last_only = sub->create_datareader(topic, one);
  ASSERT_TRUE(ours && last_only);
  const auto matched = [](fdds::DataReader* r) {
    fdds::SubscriptionMatchedStatus st;
    r->get_subscription_matched_status(st);
    return st.current_count;
  };
  for (int i = 0; i < 500 && (matched(ours) < 3 || matched(last_only) < 3); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  ASSERT_EQ(matched(ours), 3);
  ASSERT_EQ(matched(last_only), 3);
  for (int i = 0; i < 3; ++i) {
    ncs::msg::Heartbeat h;
    h.loop("status");
    h.role(std::string("role") + std::to_string(i));
    h.state(3);
    ws[static_cast<std::size_t>(i)]->publish(h);
    ws[static_cast<std::size_t>(i)]->flush(2.0);  // every reader has it (acknowledged)
  }
  const auto roles = [](fdds::DataReader* r) {
    std::vector<std::string> got;
    ncs::msg::Heartbeat h;
    fdds::SampleInfo info;
    while (r->take_next_sample(&h, &info) == ReturnCode_t::RETCODE_OK)
      if (info.valid_data) got.push_back(h.role().to_string());
    return got;
  };
  EXPECT_EQ(roles(ours), (std::vector<std::string>{"role0", "role1", "role2"}));
  EXPECT_EQ(roles(last_only), (std::vector<std::string>{"role2"}));  // the negative control
  sub->delete_datareader(ours);
  sub->delete_datareader(last_only);
  b.raw()->delete_subscriber(sub);
}

// The runtime's main thread polls every reader every few milliseconds (a safety net for a
// coalesced data-available notification) while the middleware's threads deliver on theirs, and
// Fast DDS calls on_data_available holding the reader's own lock. A poll that held the take lock
// while it waited for the reader's lock, and a delivery that held the reader's lock while it
// waited for the take lock, hung a channel's main thread in CI. Here a writer of this process
// delivers at full speed (on its own thread, under the reader's lock) while two threads poll
// without pause: every sample arrives once and in order, and the pollers never stop.
TEST(DdsLayer, PollsAndDeliveriesNeverWaitForEachOther) {
  const auto s = scenario(ncs::ClockMode::Lockstep);  // reliable, KEEP_ALL: every sample, in order
  Participant a(s, test_domain(), "writer"), b(s, test_domain(), "pollers");
  constexpr std::uint64_t kSamples = 20000;
  std::atomic<std::uint64_t> got{0}, out_of_order{0}, polls{0};
  auto r = b.reader<ncs::msg::Measurement>(
      "ncs/test/polled", TopicClass::Sample,
      [&](const ncs::msg::Measurement& x) {
        if (x.header().k() != got.load()) out_of_order++;
        got++;
      },
      ReaderRole::Record);
  auto w = a.writer<ncs::msg::Measurement>("ncs/test/polled", TopicClass::Sample);
  for (int i = 0; i < 500 && (w->matched() < 1 || r->status.matched < 1); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  ASSERT_GE(w->matched(), 1) << "writer and reader did not match over the loopback transport";
  std::atomic<bool> stop{false};
  std::vector<std::thread> pollers;
  for (int i = 0; i < 2; ++i)
    pollers.emplace_back([&] {
      while (!stop) {
        b.poll_readers();
        polls++;
      }
    });
  std::thread writer([&] {
    ncs::msg::Measurement x;
    x.header().loop("test");
    x.y({1.0, 2.0});
    for (std::uint64_t k = 0; k < kSamples && !stop; ++k) {
      x.header().k(k);
      w->publish(x);
    }
  });
  // Wait on progress: a hang is pollers or deliveries that stop moving for 10 s.
  std::uint64_t last_polls = 0, last_got = 0;
  auto moved = std::chrono::steady_clock::now();
  while (got < kSamples) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    if (polls != last_polls && (got != last_got || got == kSamples)) moved = std::chrono::steady_clock::now();
    last_polls = polls;
    last_got = got;
    if (std::chrono::steady_clock::now() - moved > std::chrono::seconds(10)) {
      // The stuck threads cannot be joined: say what stopped and end the test binary.
      std::fprintf(stderr, "HUNG: polls stuck at %llu, samples at %llu of %llu for 10 s\n",
                   static_cast<unsigned long long>(last_polls), static_cast<unsigned long long>(last_got),
                   static_cast<unsigned long long>(kSamples));
      std::fflush(stderr);
      std::_Exit(1);
    }
  }
  stop = true;
  writer.join();
  for (auto& t : pollers) t.join();
  EXPECT_EQ(got.load(), kSamples);
  EXPECT_EQ(out_of_order.load(), 0u);
  EXPECT_GT(polls.load(), 0u);
}
