#include "common/dds_record_tap.hpp"

#include <unistd.h>

#include <filesystem>

#include <spdlog/spdlog.h>

#include "common/realtime_setup.hpp"

#include "common/dds_participant.hpp"
#include "common/topics.hpp"

namespace ncs::dds {

// The DDS-free core (common/records.hpp) keeps copies of the FLAG_* constants of idl/ncs.idl so that it
// needs no generated header; here, where both are visible, the copies must equal the IDL.
static_assert(kFlagTransmitted == msg::FLAG_TRANSMITTED && kFlagDropped == msg::FLAG_DROPPED &&
                  kFlagHeld == msg::FLAG_HELD && kFlagSaturated == msg::FLAG_SATURATED &&
                  kFlagTimeout == msg::FLAG_TIMEOUT,
              "common/records.hpp kFlag* differ from the FLAG_* constants of idl/ncs.idl");

Stamp stamp_of(const msg::SampleHeader& h, std::int64_t recv_ns) {
  return Stamp{h.k(), h.t(), h.sensor_stamp_ns(), h.send_stamp_ns(), recv_ns, h.intended_ns()};
}
StateRecord record_of(const msg::PlantState& m, std::int64_t recv_ns) {
  StateRecord r{stamp_of(m.header(), recv_ns), from_seq(m.x()), Eigen::Vector3d::Zero(), m.u_applied(), {}};
  if (m.pose().size() == 3) r.pose = Eigen::Vector3d(m.pose()[0], m.pose()[1], m.pose()[2]);
  return r;
}
MeasurementRecord record_of(const msg::Measurement& m, std::int64_t recv_ns) {
  return MeasurementRecord{stamp_of(m.header(), recv_ns), from_seq(m.y())};
}
SignalRecord record_of(const msg::QuantizedSignal& m, std::int64_t recv_ns) {
  return SignalRecord{stamp_of(m.header(), recv_ns),
                      from_seq(m.value()),
                      std::vector<int>(m.sign().begin(), m.sign().end()),
                      std::vector<long>(m.level().begin(), m.level().end()),
                      m.flags(),
                      m.source_k(),
                      m.bits()};
}
CommandRecord record_of(const msg::Command& m, std::int64_t recv_ns) {
  return CommandRecord{stamp_of(m.header(), recv_ns), m.v()};
}
InputRecord record_of(const msg::AppliedInput& m, std::int64_t recv_ns) {
  return InputRecord{stamp_of(m.header(), recv_ns), m.u(), m.u_requested(), m.flags()};
}
TelemetryRecord record_of(const msg::Telemetry& m, std::int64_t recv_ns) {
  return TelemetryRecord{
      stamp_of(m.header(), recv_ns), from_seq(m.theta_hat()), from_seq(m.z()), m.alpha_n(), m.v(), m.Vq(), m.step_ns()};
}

LocalRecords::LocalRecords(const Scenario& scenario, std::string out_dir, const std::string& process)
    : scenario_(scenario), out_dir_(std::move(out_dir)) {
  if (records_mcap(scenario)) {
    const std::string name = process.empty() ? "process-" + std::to_string(::getpid()) : process;
    mcap_ = std::make_unique<McapSink>((std::filesystem::path(out_dir_) / "mcap" / (name + ".mcap")).string());
  }
}

LocalRecords::~LocalRecords() {
  stop_writer();
  try {
    flush();
    if (mcap_) mcap_->close();
  } catch (...) {
  }
}

void LocalRecords::start_writer(int nice) {
  if (writer_.joinable()) return;
  writer_ = std::thread([this, nice] {
    // Below the loop: normal scheduling (the process may be SCHED_FIFO, which threads inherit), niced.
    set_thread_normal(nice);
    std::unique_lock<std::mutex> lock(writer_mutex_);
    while (!writer_stop_) {
      writer_cv_.wait_for(lock, std::chrono::milliseconds(100), [this] { return writer_stop_; });
      lock.unlock();
      try {
        flush();
      } catch (const std::exception& e) {
        spdlog::error("recording: {}", e.what());
      }
      lock.lock();
    }
  });
}

void LocalRecords::stop_writer() {
  if (!writer_.joinable()) return;
  {
    std::lock_guard<std::mutex> lock(writer_mutex_);
    writer_stop_ = true;
  }
  writer_cv_.notify_all();
  writer_.join();
}

std::uint64_t LocalRecords::lost() const {
  std::uint64_t n = 0;
  std::lock_guard<std::mutex> lock(mutex_);
  for (const auto& [topic, s] : streams_)
    if (s.queue) n += s.queue->lost();
  return n;
}

LocalRecords::Stream* LocalRecords::open_locked(const std::string& topic) {
  // "ncs/<loop>/<signal>"
  const auto a = topic.find('/'), b = topic.rfind('/');
  if (a == std::string::npos || b == a || topic.compare(0, a, "ncs") != 0) return nullptr;
  const std::string loop_name = topic.substr(a + 1, b - a - 1), signal = topic.substr(b + 1);
  const LoopConfig* loop = nullptr;
  for (const auto& l : scenario_.loops)
    if (l.name == loop_name) loop = &l;
  if (!loop) return nullptr;
  const auto n = static_cast<Eigen::Index>(loop->plant.order);
  const auto r = static_cast<Eigen::Index>(loop->controller.theta_hat0.size());
  std::string header;
  if (signal == topic::kState)
    header = state_header(n);
  else if (signal == topic::kMeasurement)
    header = measurement_header(n);
  else if (signal == topic::kMeasurementQ)
    header = signal_header(n, "x");
  else if (signal == topic::kCommand)
    header = command_header();
  else if (signal == topic::kCommandQ)
    header = signal_header(1, "v");
  else if (signal == topic::kInput)
    header = input_header();
  else if (signal == topic::kTelemetry)
    header = telemetry_header(r, n);
  else
    return nullptr;
  Stream& s = streams_[topic];
  if (s.loop.empty()) {
    s.loop = loop_name;
    if (records_csv(scenario_)) {
      const auto dir = std::filesystem::path(out_dir_) / loop_name;
      std::filesystem::create_directories(dir);
      s.csv = std::make_unique<CsvStream>((dir / (signal + ".csv")).string(), header);
    }
    if (signal == topic::kState) s.errors = std::make_shared<const TrueErrors>(*loop);
  }
  return &s;
}

void LocalRecords::close_mcap() {
  std::lock_guard<std::mutex> f(flush_mutex_);
  if (mcap_) mcap_->close();
}

void LocalRecords::flush() {
  std::lock_guard<std::mutex> f(flush_mutex_);
  std::lock_guard<std::mutex> lock(mutex_);
  for (auto& [topic, s] : streams_) {
    if (!s.queue) continue;
    rows_.clear();
    s.queue->format(s.csv ? &rows_ : nullptr, mcap_.get(), topic, s.loop);
    if (rows_.empty()) continue;
    s.csv->append_rows(rows_);
    s.csv->flush();
  }
  if (mcap_) mcap_->flush();  // one chunk per flush: a killed process keeps every earlier one
  if (rows_.capacity() > (1u << 22)) rows_.shrink_to_fit();
  std::uint64_t lost = 0;
  for (const auto& [topic, s] : streams_)
    if (s.queue) lost += s.queue->lost();
  if (lost > reported_lost_) {
    spdlog::error("recording: {} rows lost: the file writer fell behind the loop (queues of {} rows full)",
                  lost - reported_lost_, 1u << 14);
    reported_lost_ = lost;
  }
}

}  // namespace ncs::dds
