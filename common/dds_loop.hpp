// Helpers shared by the loop nodes: header filling, expected match counts.
#pragma once

#include "common/dds_participant.hpp"
#include "common/dds_process.hpp"

namespace ncs::dds {

// Readers a sample writer must have matched before the loop starts: the next unit, plus the recorder.
// Readers a Sample writer waits for before the run starts: the downstream unit(s), and the
// recorder when it observes the samples (not with local recording: the unit writes the rows).
inline int expected_readers(const Scenario& s, int downstream) {
  return downstream + (s.recording.enabled && !records_locally(s) ? 1 : 0);
}

inline void fill_header(msg::SampleHeader& h, const std::string& loop, std::uint64_t k, double t, std::int64_t sensor_ns) {
  h.loop(loop);
  h.k(k);
  h.t(t);
  h.sensor_stamp_ns(sensor_ns);
}

template <typename W>
bool writer_ready(const W& w, int expected) {
  return w && w->matched() >= expected;
}
template <typename R>
bool reader_ready(const R& r) {
  return r && r->status.matched.load() >= 1;
}

}  // namespace ncs::dds
