// MCAP recording of the signal topics (recording.format: mcap or both; docs/RECORDING.md): the bytes of a
// sample as the middleware carries it (the generated PubSubType's CDR: encapsulation header + XCDR1 body),
// in a channel per topic whose schema is idl/ncs.idl (encoding omgidl, name the type's full name).
// A process writes its own fragment <out>/mcap/<process>.mcap (McapSink); at the end of the run ncs-record
// (and ncs-summarize, after a crash) merges the fragments into <out>/run.mcap (mcap::merge_run).
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>

#include "common/mcap.hpp"
#include "common/records.hpp"
#include "ncs.h"
#include "ncsPubSubTypes.h"

namespace ncs::dds {

// idl/ncs.idl, embedded at build time: the schema of every channel.
const std::string& ncs_idl_text();

// The sample of a record: the inverse of record_of (common/dds_record_tap.hpp) given the loop name, field for
// field (recv_ns and the state's z are the recorder's, not the sample's).
msg::PlantState msg_of(const StateRecord& r, const std::string& loop);
msg::Measurement msg_of(const MeasurementRecord& r, const std::string& loop);
msg::QuantizedSignal msg_of(const SignalRecord& r, const std::string& loop);
msg::Command msg_of(const CommandRecord& r, const std::string& loop);
msg::AppliedInput msg_of(const InputRecord& r, const std::string& loop);
msg::Telemetry msg_of(const TelemetryRecord& r, const std::string& loop);

// One MCAP file of signal samples, written from one thread at a time (a mutex, never on the control path:
// the units call it from the thread that writes their files, the recorder from its listeners). The file is
// created with the first sample. add() serializes into the open chunk; flush() writes the chunk (one per
// flush, at most ~1 MiB); close() the summary and the footer. log_time: the row's recv_ns (when the unit
// wrote it, or the recorder received it); publish_time: the sample's send stamp; sequence: k.
class McapSink {
 public:
  explicit McapSink(std::string path) : path_(std::move(path)) {}
  ~McapSink();  // closes; says how many samples came too late for the file
  void add(const std::string& topic, const std::string& loop, const StateRecord& r);
  void add(const std::string& topic, const std::string& loop, const MeasurementRecord& r);
  void add(const std::string& topic, const std::string& loop, const SignalRecord& r);
  void add(const std::string& topic, const std::string& loop, const CommandRecord& r);
  void add(const std::string& topic, const std::string& loop, const InputRecord& r);
  void add(const std::string& topic, const std::string& loop, const TelemetryRecord& r);
  void flush();
  void close();
  const std::string& path() const { return path_; }

 private:
  template <typename M>
  void write(const std::string& topic, const M& m, const Stamp& s);
  mcap::Writer& writer();
  std::string path_;
  std::mutex mutex_;
  std::unique_ptr<mcap::Writer> writer_;
  std::map<std::string, std::uint16_t> channels_;  // by topic
  std::string bytes_;
  bool closed_{false};
  std::uint64_t after_close_{0};  // samples that came after close(): not in the file
};

// recording.format: mcap writes no CSV file, but the summary is computed from the rows: writes
// <dir>/<loop>/<signal>.csv of the scenario's loops from the messages of the MCAP file at mcap_path (each
// deserialized and turned into its row as the recorder would, recv_ns = log time). Returns the rows written.
std::uint64_t mcap_to_csv(const std::string& mcap_path, const Scenario& s, const std::string& dir);

// summarize_records of the run folder out; with recording.format: mcap (no CSV file) from the rows of
// out/run.mcap (merged first from the fragments by merge(), default mcap::merge_run), expanded by mcap_to_csv
// into a scratch folder.
nlohmann::json summarize_run(const Scenario& s, const std::string& out, const RunMeta& meta,
                             const std::function<void()>& merge = {});

// The CDR bytes of a sample, exactly as the writer of the topic serializes it.
template <typename M>
void serialize_cdr(const M& m, std::string& out);

}  // namespace ncs::dds
