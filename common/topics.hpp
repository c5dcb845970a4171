// The signals of a loop, each on the topic ncs/<loop>/<signal> (docs/TOPICS.md): the one list of
// their names. The role/topic table (common/dds_contract.cpp), the input checks, the record taps
// and every node name a topic by these, so a misspelt signal does not compile.
#pragma once

namespace ncs::topic {

inline constexpr const char* kState = "state";                     // PlantState: plant (or bridge) -> sensor
inline constexpr const char* kMeasurement = "measurement";         // Measurement: sensor -> uplink
inline constexpr const char* kMeasurementQ = "measurement_q";      // QuantizedSignal: uplink -> controller
inline constexpr const char* kCommand = "command";                 // Command: controller -> downlink
inline constexpr const char* kCommandQ = "command_q";              // QuantizedSignal: downlink -> actuator
inline constexpr const char* kInput = "input";                     // AppliedInput: actuator -> plant
inline constexpr const char* kTelemetry = "telemetry";             // Telemetry: the controller's state
inline constexpr const char* kUplinkStats = "uplink_stats";        // ChannelStats of the uplink
inline constexpr const char* kDownlinkStats = "downlink_stats";    // ChannelStats of the downlink
inline constexpr const char* kHeartbeat = "heartbeat";             // Heartbeat: every process of the loop
inline constexpr const char* kRecordAck = "record_ack";            // RecordAck: recorder -> plant (lockstep)
inline constexpr const char* kUplinkOffer = "uplink_offer";        // MediumOffer: uplink -> its shared medium
inline constexpr const char* kUplinkMedium = "uplink_medium";      // MediumOutcome: the medium -> uplink
inline constexpr const char* kDownlinkOffer = "downlink_offer";    // MediumOffer: downlink -> its shared medium
inline constexpr const char* kDownlinkMedium = "downlink_medium";  // MediumOutcome: the medium -> downlink

// A channel's own topics by its direction.
inline constexpr const char* stats(bool uplink) { return uplink ? kUplinkStats : kDownlinkStats; }
inline constexpr const char* offer(bool uplink) { return uplink ? kUplinkOffer : kDownlinkOffer; }
inline constexpr const char* medium(bool uplink) { return uplink ? kUplinkMedium : kDownlinkMedium; }

}  // namespace ncs::topic
