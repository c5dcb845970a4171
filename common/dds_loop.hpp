// Helpers shared by the loop nodes: header filling, expected match counts.
#pragma once

#include <string>
#include <vector>

#include "common/dds_contract.hpp"
#include "common/dds_participant.hpp"
#include "common/dds_process.hpp"

namespace ncs::dds {

// Readers a sample writer must have matched before the loop starts: the next unit, plus the recorder.
// Readers a Sample writer waits for before the run starts: the downstream unit(s), and the
// recorder when it observes the samples (not with local recording: the unit writes the rows).
inline int expected_readers(const Scenario& s, int downstream) {
  return downstream + (s.recording.enabled && !records_locally(s) ? 1 : 0);
}

// The participant name of a peer role's process: "ncs-<role>/", a medium's "ncs-medium/<name>".
inline std::string participant_prefix(const std::string& role) {
  if (role.rfind("medium:", 0) == 0) return "ncs-medium/" + role.substr(7);
  return "ncs-" + role + "/";
}
// The roles of `roles` none of whose writers `writers` holds.
inline std::vector<std::string> unmatched_roles(const Participant& p, const MatchedPeers& writers,
                                                const std::vector<std::string>& roles) {
  std::vector<std::string> out;
  for (const auto& role : roles)
    if (!p.matched_peer_of(writers, {participant_prefix(role)})) out.push_back(role);
  return out;
}

inline void fill_header(msg::SampleHeader& h, const std::string& loop, std::uint64_t k, double t,
                        std::int64_t sensor_ns) {
  h.loop(loop);
  h.k(k);
  h.t(t);
  h.sensor_stamp_ns(sensor_ns);
}

// A writer is ready once `expected` readers matched it. Either check notes what it still waits
// for (Participant::note_waiting): a start-up timeout names every such endpoint and its peers.
template <typename W>
bool writer_ready(const W& w, int expected) {
  if (!w) return false;
  const bool ready = w->matched() >= expected;
  w->participant().note_waiting("writer " + w->topic(),
                                ready ? ""
                                      : "waits for " + std::to_string(expected) + " reader(s), matched " +
                                            std::to_string(w->matched()) + " (" +
                                            w->participant().peer_names(w->matched_readers()) + ")");
  return ready;
}
// How long a writer of `signal` waits after matching an external unit's reader before it counts
// as ready: the match is seen from our side only, and the external participant may not have
// matched our writer yet (its discovery of our endpoints lags ours of its). A VOLATILE sample
// sent before that is dropped on its side: in lockstep the loop's first sample, and the run
// stalled at clock.step_timeout (a Cyclone DDS controller under dds.ros2_names, once in CI). The
// emulator's own units say so on their heartbeats; an external unit need not publish any.
inline constexpr std::int64_t kExternalSettleNs = 1000000000LL;
inline bool external_reader(const LoopConfig& loop, const std::string& signal) {
  for (const auto& role : subscribing_roles(signal))
    if (unit_external(loop, role)) return true;
  return false;
}
// writer_ready for the writer of `signal`: also kExternalSettleNs after its latest match when an
// external unit reads the signal.
template <typename W>
bool writer_ready(const W& w, int expected, const LoopConfig& loop, const std::string& signal) {
  if (!writer_ready(w, expected)) return false;
  if (!external_reader(loop, signal) || monotonic_ns() - w->matched_at_ns() >= kExternalSettleNs) return true;
  w->participant().note_waiting("writer " + w->topic(), "matched the external unit's reader less than " +
                                                            std::to_string(kExternalSettleNs / 1000000) + " ms ago");
  return false;
}
// A reader of `signal` is ready once it matched the writer of a unit that publishes the signal
// (publishing_roles): one of our processes, known by its participant name "ncs-<role>/...", or,
// when that unit is external (the user's own participant, any name), any writer. Not merely some
// writer of the topic: one that is not the loop's (an injector, a stray program) made a lockstep
// unit ready before it had matched its upstream writer, and the loop's first best-effort sample
// was dropped on the reader's side.
template <typename R>
bool reader_ready(const R& r, const ProcessContext& ctx, const LoopConfig& loop, const std::string& signal) {
  if (!r) return false;
  std::vector<std::string> prefixes;
  std::string roles;
  bool external = false;
  for (const auto& role : publishing_roles(signal)) {
    external = external || unit_external(loop, role);
    prefixes.push_back("ncs-" + role + "/");
    roles += (roles.empty() ? "" : " or ") + role + (unit_external(loop, role) ? " (external)" : "");
  }
  const bool ready =
      external ? r->status.matched.load() >= 1 : ctx.participant->matched_peer_of(r->status.writers, prefixes);
  ctx.participant->note_waiting(
      "reader " + r->topic(),
      ready ? "" : "waits for the writer of " + roles + ", matched " + ctx.participant->peer_names(r->status.writers));
  return ready;
}

}  // namespace ncs::dds
