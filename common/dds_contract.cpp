#include "common/dds_contract.hpp"

#include <map>
#include <sstream>

#include "common/dds_participant.hpp"
#include "common/topics.hpp"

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
  os << ", liveliness AUTOMATIC lease " << seconds(q.liveliness().lease_duration)
     << (writer ? " or shorter" : " or longer");
  os << ", data representation XCDR1";
  return os.str();
}

}  // namespace

namespace {
const std::map<std::string, std::vector<RoleEndpoint>>& endpoint_table() {
  static const std::vector<RoleEndpoint> clock = {{topic::kState, "PlantState", true, true, true},
                                                  {topic::kInput, "AppliedInput", false, true, true},
                                                  {topic::kRecordAck, "RecordAck", false, true, false}};
  static const std::map<std::string, std::vector<RoleEndpoint>> table = {
      {"sensor",
       {{topic::kState, "PlantState", false, true, true}, {topic::kMeasurement, "Measurement", true, true, true}}},
      {"uplink",
       {{topic::kMeasurement, "Measurement", false, true, true},
        {topic::kMeasurementQ, "QuantizedSignal", true, true, true},
        {topic::kUplinkStats, "ChannelStats", true, false, false},
        {topic::kUplinkOffer, "MediumOffer", true, true, false, true},
        {topic::kUplinkMedium, "MediumOutcome", false, true, false, true}}},
      {"controller",
       {{topic::kMeasurementQ, "QuantizedSignal", false, true, true},
        {topic::kCommand, "Command", true, true, true},
        {topic::kTelemetry, "Telemetry", true, true, false}}},
      {"downlink",
       {{topic::kCommand, "Command", false, true, true},
        {topic::kCommandQ, "QuantizedSignal", true, true, true},
        {topic::kDownlinkStats, "ChannelStats", true, false, false},
        {topic::kDownlinkOffer, "MediumOffer", true, true, false, true},
        {topic::kDownlinkMedium, "MediumOutcome", false, true, false, true}}},
      {"actuator",
       {{topic::kCommandQ, "QuantizedSignal", false, true, true}, {topic::kInput, "AppliedInput", true, true, true}}},
      {"medium",
       {{topic::kUplinkOffer, "MediumOffer", false, true, true, true},
        {topic::kUplinkMedium, "MediumOutcome", true, true, true, true},
        {topic::kDownlinkOffer, "MediumOffer", false, true, true, true},
        {topic::kDownlinkMedium, "MediumOutcome", true, true, true, true}}},
      {"plant", clock},
      {"bridge", clock},
      {"recorder",
       {{topic::kUplinkStats, "ChannelStats", false, false, true},
        {topic::kDownlinkStats, "ChannelStats", false, false, true},
        {topic::kState, "PlantState", false, true, true},
        {topic::kMeasurement, "Measurement", false, true, true},
        {topic::kMeasurementQ, "QuantizedSignal", false, true, true},
        {topic::kCommand, "Command", false, true, true},
        {topic::kTelemetry, "Telemetry", false, true, true},
        {topic::kCommandQ, "QuantizedSignal", false, true, true},
        {topic::kInput, "AppliedInput", false, true, true},
        {topic::kRecordAck, "RecordAck", true, true, false}}}};
  return table;
}
}  // namespace

std::vector<std::string> publishing_roles(const std::string& signal) {
  std::vector<std::string> roles;
  for (const auto& [role, endpoints] : endpoint_table())
    for (const auto& e : endpoints)
      if (e.publish && signal == e.signal) roles.push_back(role);
  return roles;
}

void check_role_endpoint(const std::string& role, const std::string& topic, bool writer) {
  const std::size_t slash = topic.rfind('/');
  const std::string signal = slash == std::string::npos ? topic : topic.substr(slash + 1);
  if (signal == topic::kHeartbeat) return;
  for (const auto& e : role_endpoints(role))
    if (signal == e.signal && e.publish == writer) return;
  throw Error("ncs-" + role + ": a " + (writer ? "writer" : "reader") + " of " + topic +
              " is not in the role/topic table (common/dds_contract.cpp): the external contract, the security "
              "permissions and ncs-check would not know it");
}

std::vector<std::string> subscribing_roles(const std::string& signal) {
  std::vector<std::string> roles;
  for (const auto& [role, endpoints] : endpoint_table())
    for (const auto& e : endpoints)
      if (!e.publish && signal == e.signal) roles.push_back(role);
  return roles;
}

const std::vector<RoleEndpoint>& role_endpoints(const std::string& role) {
  const auto& table = endpoint_table();
  const auto it = table.find(role);
  if (it == table.end()) throw Error("no topics are defined for role '" + role + "' (common/dds_contract.cpp)");
  return it->second;
}

std::vector<EndpointContract> external_contract(const Scenario& s, const LoopConfig& loop, const std::string& role) {
  // What the unit reads and writes (docs/TOPICS.md). Its writers must offer at least what our
  // readers request (reliability, deadline no longer, liveliness lease no longer, XCDR1): the
  // QoS of our writers of the same topic is exactly that. Its readers must request no more than
  // our writers offer: the QoS of our control-path readers.
  std::vector<RoleEndpoint> io = role_endpoints(role);
  if (role == "plant" || role == "bridge" || role == "recorder" || role == "medium")
    throw Error("external_contract: no contract for role '" + role +
                "' (the loop's clock, the recorder and a shared medium cannot be external)");
  io.push_back({topic::kHeartbeat, "Heartbeat", true, false, false});
  std::vector<EndpointContract> out;
  for (const auto& e : io) {
    if (e.medium) continue;  // an external channel cannot be attached to a shared medium (scenario check)
    EndpointContract c;
    c.direction = e.publish ? "publish" : "subscribe";
    c.topic = wire_topic(s, topic_name(loop.name, e.signal));
    c.type = type_name(s, e.type);
    const TopicClass cls = e.sample ? TopicClass::Sample : TopicClass::Status;
    c.qos = e.publish ? describe(writer_qos(s, cls), true) : describe(reader_qos(s, cls, ReaderRole::Control), false);
    c.required = e.required;
    out.push_back(c);
  }
  return out;
}

}  // namespace ncs::dds
