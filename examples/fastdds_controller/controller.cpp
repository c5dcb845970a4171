// An external controller for the NCS emulator in C++ with Fast DDS 2.9 (docs/EXTERNAL.md): the
// same program as examples/cyclone_controller/controller.c, on the other vendor. It replaces
// ncs-controller in a loop whose scenario says loops.<loop>.controller.external: true: takes
// ncs/<loop>/measurement_q (QuantizedSignal), runs the Section V law (examples/law/section5_law.h)
// and publishes ncs/<loop>/command (Command) and ncs/<loop>/telemetry (Telemetry).
//
//   ncs-example-fastdds-controller --domain N --loop qbot [--realtime --period 0.01]
//       [--profiles FILE] [--c 1.5,0.9] [--gamma 0.1] [--L-theta 0.2] [--theta-hat0 0]
//       [--setpoint 1] [--damping v2] [--deadline S] [--lease 2] [--count K] [--ros2-names]
//
// Transport: the participant comes from the default profile of a Fast DDS XML profiles file:
// --profiles FILE, else $FASTRTPS_DEFAULT_PROFILES_FILE, else the emulator's loopback profile
// (common/profiles/ncs_loopback.xml: shared memory + UDPv4 on 127.0.0.1, no multicast). Without
// one of them it refuses to start rather than use Fast DDS's defaults (multicast on every
// interface). Stops on SIGINT / SIGTERM (exit 0), or after --count samples.
#include <algorithm>
#include <cmath>
#include <csignal>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <iostream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/core/condition/WaitSet.hpp>
#include <fastdds/dds/topic/Topic.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>

#include "ncs.h"
#include "ncsPubSubTypes.h"
#include "section5_law.h"

#ifndef NCS_LOOPBACK_PROFILE
#define NCS_LOOPBACK_PROFILE ""
#endif

using namespace eprosima::fastdds::dds;
using eprosima::fastrtps::Duration_t;

namespace {
volatile std::sig_atomic_t g_stop = 0;
void on_signal(int) { g_stop = 1; }

long long monotonic_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<long long>(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}

int usage(const char* argv0) {
  std::cerr << "usage: " << argv0
            << " --domain N --loop NAME [--realtime] [--period T] [--profiles FILE] [--c c1,c2,...]\n"
               "          [--gamma G] [--L-theta L] [--theta-hat0 TH] [--setpoint XS] [--damping v2|v-abs-v]\n"
               "          [--deadline S] [--lease S] [--count K] [--ros2-names]\n";
  return 2;
}
}  // namespace

int main(int argc, char** argv) {
  ncs_law w;
  std::memset(&w, 0, sizeof w);
  w.n = 2;
  w.c[0] = 1.5;
  w.c[1] = 0.9;
  w.gamma = 0.1;
  w.L = 0.2;
  w.setpoint = 1.0;
  int domain = -1;
  bool realtime = false, ros2 = false;
  std::string loop, profiles;
  double period = 0.01, deadline = -1.0, lease = 2.0;
  long long count = -1;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--realtime") {
      realtime = true;
      continue;
    }
    if (a == "--ros2-names") {
      ros2 = true;
      continue;
    }
    if (i + 1 >= argc) return usage(argv[0]);
    const std::string v = argv[++i];
    if (a == "--domain")
      domain = std::atoi(v.c_str());
    else if (a == "--loop")
      loop = v;
    else if (a == "--period")
      period = std::atof(v.c_str());
    else if (a == "--profiles")
      profiles = v;
    else if (a == "--c") {
      std::stringstream ss(v);
      std::string item;
      w.n = 0;
      while (std::getline(ss, item, ',') && w.n < MAXN) w.c[w.n++] = std::atof(item.c_str());
      if (w.n < 2) return usage(argv[0]);
    } else if (a == "--gamma")
      w.gamma = std::atof(v.c_str());
    else if (a == "--L-theta")
      w.L = std::atof(v.c_str());
    else if (a == "--theta-hat0")
      w.theta_hat = std::atof(v.c_str());
    else if (a == "--setpoint")
      w.setpoint = std::atof(v.c_str());
    else if (a == "--damping")
      w.abs_damping = v == "v-abs-v";
    else if (a == "--deadline")
      deadline = std::atof(v.c_str());
    else if (a == "--lease")
      lease = std::atof(v.c_str());
    else if (a == "--count")
      count = std::atoll(v.c_str());
    else
      return usage(argv[0]);
  }
  if (domain < 0 || domain > 232 || loop.empty() || loop.size() > 31 || !(period > 0)) return usage(argv[0]);
  // The emulator's readers request dds.deadline_factor x T (3 T), rounded down to the nanosecond
  // (29999999 ns at T = 10 ms): offering exactly 3 T may not match. 2 T does.
  if (deadline < 0) deadline = realtime ? 2.0 * period : 0.0;
  ncs_law_gains(&w);
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);

  // The participant: the default profile of the user's XML file, or the emulator's loopback profile.
  auto* factory = DomainParticipantFactory::get_instance();
  if (profiles.empty() && std::getenv("FASTRTPS_DEFAULT_PROFILES_FILE"))
    profiles = std::getenv("FASTRTPS_DEFAULT_PROFILES_FILE");
  if (profiles.empty()) profiles = NCS_LOOPBACK_PROFILE;
  if (profiles.empty() || factory->load_XML_profiles_file(profiles) != ReturnCode_t::RETCODE_OK) {
    std::cerr << "cannot load the Fast DDS profiles '" << profiles
              << "' (--profiles FILE or FASTRTPS_DEFAULT_PROFILES_FILE: e.g. common/profiles/ncs_loopback.xml)\n";
    return 1;
  }
  DomainParticipant* pp = factory->create_participant(domain, factory->get_default_participant_qos());
  if (!pp) return 1;
  TypeSupport t_q(new ncs::msg::QuantizedSignalPubSubType()), t_c(new ncs::msg::CommandPubSubType()),
      t_t(new ncs::msg::TelemetryPubSubType());
  if (ros2) {  // dds.ros2_names: the ROS 2 type names (docs/EXTERNAL.md)
    t_q->setName("ncs::msg::dds_::QuantizedSignal_");
    t_c->setName("ncs::msg::dds_::Command_");
    t_t->setName("ncs::msg::dds_::Telemetry_");
  }
  const std::string pre = ros2 ? "rt/" : "";
  t_q.register_type(pp);
  t_c.register_type(pp);
  t_t.register_type(pp);
  Topic* tp_in = pp->create_topic(pre + "ncs/" + loop + "/measurement_q", t_q.get_type_name(), TOPIC_QOS_DEFAULT);
  Topic* tp_cmd = pp->create_topic(pre + "ncs/" + loop + "/command", t_c.get_type_name(), TOPIC_QOS_DEFAULT);
  Topic* tp_tel = pp->create_topic(pre + "ncs/" + loop + "/telemetry", t_t.get_type_name(), TOPIC_QOS_DEFAULT);
  Publisher* pub = pp->create_publisher(PUBLISHER_QOS_DEFAULT);
  Subscriber* sub = pp->create_subscriber(SUBSCRIBER_QOS_DEFAULT);

  // The QoS contract (docs/EXTERNAL.md). Writers: RELIABLE, lockstep KEEP_ALL / real time
  // KEEP_LAST 64, VOLATILE, deadline <= the readers' (real time 3 T), AUTOMATIC liveliness with a
  // lease <= 2 s, XCDR1.
  DataWriterQos wq = DATAWRITER_QOS_DEFAULT;
  wq.reliability().kind = RELIABLE_RELIABILITY_QOS;
  wq.reliability().max_blocking_time = Duration_t(5.0);
  if (realtime) {
    wq.history().kind = KEEP_LAST_HISTORY_QOS;
    wq.history().depth = 64;
  } else {
    wq.history().kind = KEEP_ALL_HISTORY_QOS;
    wq.resource_limits().max_samples = 256;
  }
  wq.durability().kind = VOLATILE_DURABILITY_QOS;
  if (deadline > 0) wq.deadline().period = Duration_t(deadline);
  wq.liveliness().kind = AUTOMATIC_LIVELINESS_QOS;
  wq.liveliness().lease_duration = Duration_t(lease);
  wq.liveliness().announcement_period = Duration_t(lease / 3);
  wq.representation().m_value = {XCDR_DATA_REPRESENTATION};
  wq.publish_mode().kind = SYNCHRONOUS_PUBLISH_MODE;
  // Reader: lockstep RELIABLE KEEP_ALL (every k, in order); real time BEST_EFFORT KEEP_LAST 1.
  DataReaderQos rq = DATAREADER_QOS_DEFAULT;
  rq.reliability().kind = realtime ? BEST_EFFORT_RELIABILITY_QOS : RELIABLE_RELIABILITY_QOS;
  rq.history().kind = realtime ? KEEP_LAST_HISTORY_QOS : KEEP_ALL_HISTORY_QOS;
  rq.history().depth = 1;
  rq.durability().kind = VOLATILE_DURABILITY_QOS;
  DataWriter* w_cmd = pub->create_datawriter(tp_cmd, wq);
  DataWriter* w_tel = pub->create_datawriter(tp_tel, wq);
  DataReader* rd = sub->create_datareader(tp_in, rq);
  if (!w_cmd || !w_tel || !rd) {
    std::cerr << "cannot create the endpoints\n";
    return 1;
  }
  WaitSet ws;
  ws.attach_condition(rd->get_statuscondition());
  rd->get_statuscondition().set_enabled_statuses(StatusMask::data_available());
  std::cerr << "fastdds controller: loop " << loop << ", domain " << domain << ", "
            << (realtime ? "real time" : "lockstep") << ", profiles " << profiles << "\n";

  unsigned long long expect_k = 0;
  long long handled = 0, last_k = -1;
  bool have_prev = false;
  double prev_t = 0.0;
  int code = 0;
  ncs::msg::QuantizedSignal q;
  ncs::msg::Command cmd;
  ncs::msg::Telemetry tel;
  while (!g_stop && (count < 0 || handled < count)) {
    ConditionSeq active;
    ws.wait(active, Duration_t(0.1));
    SampleInfo info;
    while (!g_stop && (count < 0 || handled < count) && rd->take_next_sample(&q, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data || q.header().loop().to_string() != loop || static_cast<int>(q.value().size()) != w.n)
        continue;
      const unsigned long long k = q.header().k();
      bool ok = realtime ? static_cast<long long>(k) > last_k : k == expect_k;  // lockstep: exactly the next k
      for (double x : q.value()) ok = ok && std::isfinite(x);
      if (!ok || !std::isfinite(q.header().t())) continue;
      const long long t0 = monotonic_ns();
      double dt = period;
      if (realtime && have_prev) dt = std::min(std::max(q.header().t() - prev_t, 0.0), 10.0 * period);
      have_prev = true;
      prev_t = q.header().t();
      step_out o;
      ncs_law_step(&w, q.value().data(), dt, &o);
      if (!std::isfinite(o.v) || !std::isfinite(w.theta_hat)) {
        std::cerr << "fastdds controller: non-finite control at k = " << k << "\n";
        code = 1;
        g_stop = 1;
        break;
      }
      cmd.header() = q.header();  // loop, k, t, sensor stamp: carried through
      cmd.header().send_stamp_ns(monotonic_ns());
      cmd.v(o.v);
      tel.header() = q.header();
      tel.theta_hat().assign(&o.theta_used, &o.theta_used + 1);
      tel.z().assign(o.z, o.z + w.n);
      tel.alpha_n(o.alpha_n);
      tel.v(o.v);
      tel.Vq(o.V);
      tel.step_ns(static_cast<double>(monotonic_ns() - t0));
      tel.header().send_stamp_ns(monotonic_ns());
      if (!w_cmd->write(&cmd) || !w_tel->write(&tel)) {
        std::cerr << "fastdds controller: write failed\n";
        code = 1;
        g_stop = 1;
        break;
      }
      expect_k = k + 1;
      last_k = static_cast<long long>(k);
      ++handled;
    }
  }
  std::cerr << "fastdds controller: " << handled << " samples handled\n";
  w_cmd->wait_for_acknowledgments(Duration_t(1.0));
  w_tel->wait_for_acknowledgments(Duration_t(1.0));
  pp->delete_contained_entities();
  factory->delete_participant(pp);
  return code;
}
