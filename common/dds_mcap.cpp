#include "common/dds_mcap.hpp"

#include <fastdds/rtps/common/SerializedPayload.h>
#include <spdlog/spdlog.h>

#include <cstring>
#include <filesystem>
#include <functional>
#include <stdexcept>

#include "common/dds_participant.hpp"
#include "common/dds_record_tap.hpp"
#include "common/topics.hpp"
#include "ncs_idl_text.hpp"  // generated from idl/ncs.idl (common/CMakeLists.txt)

namespace ncs::dds {

const std::string& ncs_idl_text() {
  static const std::string text(kNcsIdlText);
  return text;
}

namespace {
template <typename Seq>
void assign(Seq& seq, const Eigen::VectorXd& v) {
  seq.assign(v.data(), v.data() + v.size());
}
void header(msg::SampleHeader& h, const Stamp& s, const std::string& loop) {
  h.loop(loop);
  h.k(s.k);
  h.t(s.t);
  h.sensor_stamp_ns(s.sensor_ns);
  h.send_stamp_ns(s.send_ns);
  h.intended_ns(s.intended_ns);
}

// The generated type support of each sample type: PubSubOf (common/dds_participant.hpp).
template <typename M>
using TypeOf = PubSubOf<M>;
}  // namespace

msg::PlantState msg_of(const StateRecord& r, const std::string& loop) {
  msg::PlantState m;
  header(m.header(), r.s, loop);
  assign(m.x(), r.x);
  m.pose().assign(r.pose.data(), r.pose.data() + 3);  // the plant and the bridge always send the pose
  m.u_applied(r.u_applied);
  return m;
}
msg::Measurement msg_of(const MeasurementRecord& r, const std::string& loop) {
  msg::Measurement m;
  header(m.header(), r.s, loop);
  assign(m.y(), r.y);
  return m;
}
msg::QuantizedSignal msg_of(const SignalRecord& r, const std::string& loop) {
  msg::QuantizedSignal m;
  header(m.header(), r.s, loop);
  assign(m.value(), r.value);
  m.sign().assign(r.sign.begin(), r.sign.end());
  m.level().assign(r.level.begin(), r.level.end());
  m.flags(r.flags);
  m.source_k(r.source_k);
  m.bits(r.bits);
  return m;
}
msg::Command msg_of(const CommandRecord& r, const std::string& loop) {
  msg::Command m;
  header(m.header(), r.s, loop);
  m.v(r.v);
  return m;
}
msg::AppliedInput msg_of(const InputRecord& r, const std::string& loop) {
  msg::AppliedInput m;
  header(m.header(), r.s, loop);
  m.u(r.u);
  m.u_requested(r.u_requested);
  m.flags(r.flags);
  return m;
}
msg::Telemetry msg_of(const TelemetryRecord& r, const std::string& loop) {
  msg::Telemetry m;
  header(m.header(), r.s, loop);
  assign(m.theta_hat(), r.theta_hat);
  assign(m.z(), r.z);
  m.alpha_n(r.alpha_n);
  m.v(r.v);
  m.Vq(r.V);
  m.step_ns(r.step_ns);
  return m;
}

template <typename M>
void serialize_cdr(const M& m, std::string& out) {
  static thread_local typename TypeOf<M>::type type;
  static thread_local eprosima::fastrtps::rtps::SerializedPayload_t payload(type.m_typeSize);
  if (!type.serialize(const_cast<M*>(&m), &payload)) throw std::runtime_error("CDR serialization failed");
  out.assign(reinterpret_cast<const char*>(payload.data), payload.length);
}
template void serialize_cdr(const msg::PlantState&, std::string&);
template void serialize_cdr(const msg::Measurement&, std::string&);
template void serialize_cdr(const msg::QuantizedSignal&, std::string&);
template void serialize_cdr(const msg::Command&, std::string&);
template void serialize_cdr(const msg::AppliedInput&, std::string&);
template void serialize_cdr(const msg::Telemetry&, std::string&);

namespace {
// Rows of one (loop, signal) from its messages.
struct CsvOut {
  std::unique_ptr<CsvStream> csv;
  std::function<void(std::string_view, std::int64_t)> add;
};
template <typename M>
M deserialize_cdr(std::string_view data) {
  static thread_local typename TypeOf<M>::type type;
  eprosima::fastrtps::rtps::SerializedPayload_t payload(static_cast<std::uint32_t>(data.size()));
  std::memcpy(payload.data, data.data(), data.size());
  payload.length = static_cast<std::uint32_t>(data.size());
  M m;
  if (!type.deserialize(&payload, &m)) throw std::runtime_error("a message does not deserialize");
  return m;
}
}  // namespace

std::uint64_t mcap_to_csv(const std::string& mcap_path, const Scenario& s, const std::string& dir) {
  const mcap::ScanResult scan = mcap::scan(mcap_path);
  std::map<std::uint16_t, CsvOut> outs;
  std::vector<std::shared_ptr<const TrueErrors>> errors;
  for (const auto& ch : scan.channels)
    for (const auto& loop : s.loops)
      for (const char* signal : kSignals) {
        if (ch.topic != topic_name(loop.name, signal)) continue;
        const std::string sig = signal;
        const auto n = static_cast<Eigen::Index>(loop.plant.order);
        const auto r = static_cast<Eigen::Index>(loop.controller.theta_hat0.size());
        const auto d = std::filesystem::path(dir) / loop.name;
        std::filesystem::create_directories(d);
        const auto path = (d / (sig + ".csv")).string();
        CsvOut& o = outs[ch.id];
        CsvStream* csv = nullptr;
        const auto open = [&](const std::string& header) {
          o.csv = std::make_unique<CsvStream>(path, header);
          csv = o.csv.get();
        };
        if (sig == topic::kState) {
          open(state_header(n));
          auto e = std::make_shared<const TrueErrors>(loop);
          o.add = [csv, e](std::string_view b, std::int64_t t) {
            auto row = record_of(deserialize_cdr<msg::PlantState>(b), t);
            row.z = (*e)(row.x);
            csv->append(row);
          };
        } else if (sig == topic::kMeasurement) {
          open(measurement_header(n));
          o.add = [csv](std::string_view b, std::int64_t t) {
            csv->append(record_of(deserialize_cdr<msg::Measurement>(b), t));
          };
        } else if (sig == topic::kMeasurementQ || sig == topic::kCommandQ) {
          open(sig == topic::kCommandQ ? signal_header(1, "v") : signal_header(n, "x"));
          o.add = [csv](std::string_view b, std::int64_t t) {
            csv->append(record_of(deserialize_cdr<msg::QuantizedSignal>(b), t));
          };
        } else if (sig == topic::kCommand) {
          open(command_header());
          o.add = [csv](std::string_view b, std::int64_t t) {
            csv->append(record_of(deserialize_cdr<msg::Command>(b), t));
          };
        } else if (sig == topic::kInput) {
          open(input_header());
          o.add = [csv](std::string_view b, std::int64_t t) {
            csv->append(record_of(deserialize_cdr<msg::AppliedInput>(b), t));
          };
        } else {
          open(telemetry_header(r, n));
          o.add = [csv](std::string_view b, std::int64_t t) {
            csv->append(record_of(deserialize_cdr<msg::Telemetry>(b), t));
          };
        }
      }
  std::uint64_t rows = 0;
  for (const auto& m : scan.messages) {
    const auto it = outs.find(m.channel_id);
    if (it == outs.end()) continue;
    it->second.add(m.data, static_cast<std::int64_t>(m.log_time));
    ++rows;
  }
  for (auto& [id, o] : outs) o.csv->flush();
  return rows;
}

nlohmann::json summarize_run(const Scenario& s, const std::string& out, const RunMeta& meta,
                             const std::function<void()>& merge) {
  namespace fs = std::filesystem;
  if (records_csv(s)) return summarize_records(s, out, meta);
  if (merge)
    merge();
  else
    mcap::merge_run(out);
  const fs::path tmp = fs::path(out) / ".rows-from-mcap";
  fs::remove_all(tmp);
  fs::create_directories(tmp);
  if (fs::exists(fs::path(out) / "run.mcap")) mcap_to_csv((fs::path(out) / "run.mcap").string(), s, tmp.string());
  if (fs::exists(fs::path(out) / "media"))
    fs::create_directory_symlink(fs::absolute(fs::path(out) / "media"), tmp / "media");
  nlohmann::json j;
  try {
    j = summarize_records(s, tmp.string(), meta);
  } catch (...) {
    fs::remove_all(tmp);
    throw;
  }
  fs::remove_all(tmp);
  return j;
}

mcap::Writer& McapSink::writer() {
  if (!writer_) {
    std::filesystem::create_directories(std::filesystem::path(path_).parent_path());
    writer_ = std::make_unique<mcap::Writer>(path_);
  }
  return *writer_;
}

template <typename M>
void McapSink::write(const std::string& topic, const M& m, const Stamp& s) {
  if (closed_) {
    ++after_close_;
    return;
  }
  auto& w = writer();
  auto it = channels_.find(topic);
  if (it == channels_.end()) {
    static const typename TypeOf<M>::type type;
    const auto schema = w.add_schema(type.getName(), "omgidl", ncs_idl_text());
    it = channels_.emplace(topic, w.add_channel(schema, topic, "cdr")).first;
  }
  serialize_cdr(m, bytes_);
  // MCAP times are uint64 nanoseconds; the stamps are CLOCK_MONOTONIC (>= 0 once set).
  const auto t = [](std::int64_t ns) { return static_cast<std::uint64_t>(ns < 0 ? 0 : ns); };
  w.add_message(it->second, static_cast<std::uint32_t>(s.k), t(s.recv_ns), t(s.send_ns), bytes_.data(), bytes_.size());
}

#define NCS_MCAP_ADD(R)                                                               \
  void McapSink::add(const std::string& topic, const std::string& loop, const R& r) { \
    std::lock_guard<std::mutex> lock(mutex_);                                         \
    write(topic, msg_of(r, loop), r.s);                                               \
  }
NCS_MCAP_ADD(StateRecord)
NCS_MCAP_ADD(MeasurementRecord)
NCS_MCAP_ADD(SignalRecord)
NCS_MCAP_ADD(CommandRecord)
NCS_MCAP_ADD(InputRecord)
NCS_MCAP_ADD(TelemetryRecord)
#undef NCS_MCAP_ADD

McapSink::~McapSink() {
  try {
    close();
  } catch (const std::exception& e) {
    spdlog::error("recording: {}: {}", path_, e.what());
  }
  if (after_close_ > 0)
    spdlog::warn("recording: {}: {} samples after the file was closed, not in it", path_, after_close_);
}

void McapSink::flush() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (writer_) writer_->flush();
}

void McapSink::close() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (closed_) return;
  closed_ = true;
  if (writer_) writer_->close();
}

}  // namespace ncs::dds
