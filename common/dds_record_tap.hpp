// Records of the DDS samples: the conversion of each message to its row (ncs-record and the
// local taps use the same), and the local recording (recording.collect: local, the default in
// both clock modes): every Sample writer of a unit appends the row of each sample it publishes to
// <out>/<loop>/<signal>.csv, so the records are complete by construction and no unit waits for
// an observer. recv_ns of a local row is the time the unit wrote it (right after publishing).
// The row goes into a lock-free queue (MpmcQueue: no lock, no system call on the control path);
// in lockstep the main thread writes the files every 100 ms, in real time a writer thread of its
// own at normal scheduling (below the loop's SCHED_FIFO threads, niced otherwise). With recording.format
// mcap or both the same thread also rebuilds each sample from its row and writes its CDR bytes to the
// process's MCAP fragment <out>/mcap/<process>.mcap (common/dds_mcap.hpp): nothing more on the control path.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "common/dds_mcap.hpp"
#include "common/mpmc_queue.hpp"

#include "common/records.hpp"
#include "common/scenario.hpp"
#include "ncs.h"

namespace ncs::dds {

std::int64_t monotonic_ns();

Stamp stamp_of(const msg::SampleHeader& h, std::int64_t recv_ns);
StateRecord record_of(const msg::PlantState& m, std::int64_t recv_ns);
MeasurementRecord record_of(const msg::Measurement& m, std::int64_t recv_ns);
SignalRecord record_of(const msg::QuantizedSignal& m, std::int64_t recv_ns);
CommandRecord record_of(const msg::Command& m, std::int64_t recv_ns);
InputRecord record_of(const msg::AppliedInput& m, std::int64_t recv_ns);
TelemetryRecord record_of(const msg::Telemetry& m, std::int64_t recv_ns);

// The signal files a process writes itself: one file per (loop, signal), opened (with its
// header) when the first writer of that topic is created. A published sample costs the unit a
// copy into a queue (record_tap); the rows are formatted and written by flush(), which the
// process's main thread calls every 100 ms and before it reports DONE, off the loop's path.
class LocalRecords {
 public:
  // process: the name of this process's MCAP fragment (e.g. "sensor-loop1").
  LocalRecords(const Scenario& scenario, std::string out_dir, const std::string& process = "");
  ~LocalRecords();

  class Queue {
   public:
    virtual ~Queue() = default;
    // Empties the queue: appends the rows to *rows (if given), the samples to *mcap (if given).
    virtual void format(std::string* rows, McapSink* mcap, const std::string& topic, const std::string& loop) = 0;
    virtual std::uint64_t lost() const = 0;  // rows refused by a full queue
  };
  template <typename R>
  class TypedQueue : public Queue {
   public:
    // 16384 rows: 16 s at 1 kHz before a writer that is starved of CPU loses a row.
    TypedQueue() : queued_(1u << 14) {}
    void push(R&& r) {
      if (!queued_.push(std::move(r))) lost_.fetch_add(1, std::memory_order_relaxed);
    }
    void format(std::string* rows, McapSink* mcap, const std::string& topic, const std::string& loop) override {
      R r;
      while (queued_.pop(r)) {
        if (complete) complete(r);
        if (rows) append_row(*rows, r);
        if (mcap) mcap->add(topic, loop, r);
      }
    }
    std::uint64_t lost() const { return lost_.load(std::memory_order_relaxed); }
    std::function<void(R&)> complete;  // what the row needs beyond the sample (the state's z), at format time

   private:
    MpmcQueue<R> queued_;
    std::atomic<std::uint64_t> lost_{0};
  };

  // The queue of topic "ncs/<loop>/<signal>", or nullptr when the topic is not one of the seven
  // recorded signals of a loop of the scenario.
  template <typename R>
  TypedQueue<R>* queue(const std::string& topic) {
    std::lock_guard<std::mutex> lock(mutex_);
    Stream* s = open_locked(topic);
    if (!s) return nullptr;
    if (!s->queue) {
      auto q = std::make_unique<TypedQueue<R>>();
      if constexpr (std::is_same_v<R, StateRecord>) q->complete = [e = s->errors](StateRecord& r) { r.z = (*e)(r.x); };
      s->queue = std::move(q);
    }
    return dynamic_cast<TypedQueue<R>*>(s->queue.get());
  }
  void flush();
  // Writes the MCAP fragment's summary and footer (after the last flush; a later sample is not recorded in it).
  void close_mcap();
  // Real time: a thread of its own writes the files every 100 ms (normal scheduling, niced by
  // `nice`), so the process's main thread, a timer on the control path, never touches a file.
  void start_writer(int nice);
  bool has_writer() const { return writer_.joinable(); }
  // Rows refused by a full queue (the writer fell behind), all topics.
  std::uint64_t lost() const;

 private:
  void stop_writer();
  struct Stream {
    std::unique_ptr<CsvStream> csv;
    std::unique_ptr<Queue> queue;
    std::shared_ptr<const TrueErrors> errors;  // state: z of the true state
    std::string loop;
  };
  Stream* open_locked(const std::string& topic);

  const Scenario& scenario_;
  std::string out_dir_;
  mutable std::mutex mutex_;               // streams_
  std::mutex flush_mutex_;                 // one flush at a time
  std::map<std::string, Stream> streams_;  // by topic
  std::string rows_;
  std::uint64_t reported_lost_{0};
  std::unique_ptr<McapSink> mcap_;  // recording.format mcap or both
  std::thread writer_;
  std::mutex writer_mutex_;
  std::condition_variable writer_cv_;
  bool writer_stop_{false};
};

// The tap of a writer: queues the record of each published sample (types that are no signal: none).
template <typename T>
std::function<void(const T&)> record_tap(LocalRecords& records, const std::string& topic) {
  if constexpr (std::is_same_v<T, msg::PlantState> || std::is_same_v<T, msg::Measurement> ||
                std::is_same_v<T, msg::QuantizedSignal> || std::is_same_v<T, msg::Command> ||
                std::is_same_v<T, msg::AppliedInput> || std::is_same_v<T, msg::Telemetry>) {
    using R = decltype(record_of(std::declval<const T&>(), 0));
    auto* q = records.queue<R>(topic);
    if (!q) return {};
    return [q](const T& m) { q->push(record_of(m, monotonic_ns())); };
  } else {
    (void)records;
    (void)topic;
    return {};
  }
}

}  // namespace ncs::dds
