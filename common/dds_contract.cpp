#include "common/dds_contract.hpp"

#include <sstream>

#include "common/dds_participant.hpp"

namespace ncs::dds {
namespace {

std::string seconds(const eprosima::fastrtps::Duration_t& d) {
  if (d == eprosima::fastrtps::c_TimeInfinite) return "infinite";
  std::ostringstream os;
  os << d.to_ns() * 1e-9 << " s";
  return os.str();
}

// One line in the words of the DDS specification: what the external endpoint sets.
template <typename Qos>
std::string describe(const Qos& q, bool writer) {
  std::ostringstream os;
  os << (q.reliability().kind == fdds::RELIABLE_RELIABILITY_QOS ? "RELIABLE" : "BEST_EFFORT");
  if (q.history().kind == fdds::KEEP_ALL_HISTORY_QOS)
    os << ", KEEP_ALL (max_samples " << q.resource_limits().max_samples << ")";
  else
    os << ", KEEP_LAST " << q.history().depth;
  os << ", " << (q.durability().kind == fdds::TRANSIENT_LOCAL_DURABILITY_QOS ? "TRANSIENT_LOCAL" : "VOLATILE");
  if (q.deadline().period == eprosima::fastrtps::c_TimeInfinite)
    os << ", no deadline";
  else if (writer)  // offered <= requested; the readers' request is rounded to the nanosecond
    os << ", deadline shorter than the readers' " << q.deadline().period.to_ns() << " ns (e.g. 2 T)";
  else
    os << ", deadline " << seconds(q.deadline().period) << " or longer (or none)";
  os << ", liveliness AUTOMATIC lease " << seconds(q.liveliness().lease_duration) << (writer ? " or shorter" : " or longer");
  os << ", data representation XCDR1";
  return os.str();
}

}  // namespace

std::vector<EndpointContract> external_contract(const Scenario& s, const LoopConfig& loop, const std::string& role) {
  // What the unit reads and writes (docs/TOPICS.md). Its writers must offer at least what our
  // readers request (reliability, deadline no longer, liveliness lease no longer, XCDR1): the
  // QoS of our writers of the same topic is exactly that. Its readers must request no more than
  // our writers offer: the QoS of our control-path readers.
  struct Io {
    const char* signal;
    const char* type;
    bool publish;
    TopicClass cls;
    bool required;
  };
  std::vector<Io> io;
  if (role == "sensor") io = {{"state", "PlantState", false, TopicClass::Sample, true},
                             {"measurement", "Measurement", true, TopicClass::Sample, true}};
  else if (role == "uplink") io = {{"measurement", "Measurement", false, TopicClass::Sample, true},
                                  {"measurement_q", "QuantizedSignal", true, TopicClass::Sample, true},
                                  {"uplink_stats", "ChannelStats", true, TopicClass::Status, false}};
  else if (role == "controller") io = {{"measurement_q", "QuantizedSignal", false, TopicClass::Sample, true},
                                      {"command", "Command", true, TopicClass::Sample, true},
                                      {"telemetry", "Telemetry", true, TopicClass::Sample, true}};
  else if (role == "downlink") io = {{"command", "Command", false, TopicClass::Sample, true},
                                    {"command_q", "QuantizedSignal", true, TopicClass::Sample, true},
                                    {"downlink_stats", "ChannelStats", true, TopicClass::Status, false}};
  else if (role == "actuator") io = {{"command_q", "QuantizedSignal", false, TopicClass::Sample, true},
                                    {"input", "AppliedInput", true, TopicClass::Sample, true}};
  else
    throw Error("external_contract: no contract for role '" + role + "'");
  io.push_back({"heartbeat", "Heartbeat", true, TopicClass::Status, false});
  std::vector<EndpointContract> out;
  for (const auto& e : io) {
    EndpointContract c;
    c.direction = e.publish ? "publish" : "subscribe";
    c.topic = wire_topic(s, topic_name(loop.name, e.signal));
    c.type = type_name(s, e.type);
    c.qos = e.publish ? describe(writer_qos(s, e.cls), true) : describe(reader_qos(s, e.cls, ReaderRole::Control), false);
    c.required = e.required;
    out.push_back(c);
  }
  return out;
}

}  // namespace ncs::dds
