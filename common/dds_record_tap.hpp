// Records of the DDS samples: the conversion of each message to its row (ncs-record and the
// local taps use the same), and the local recording of lockstep runs (recording.collect: local):
// every Sample writer of a unit appends the row of each sample it publishes to
// <out>/<loop>/<signal>.csv, so the records are complete by construction and no unit waits for
// an observer. recv_ns of a local row is the time the unit wrote it (right after publishing).
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>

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
  LocalRecords(const Scenario& scenario, std::string out_dir);
  ~LocalRecords();

  class Queue {
   public:
    virtual ~Queue() = default;
    virtual void format(std::string& rows) = 0;  // appends the queued rows, empties the queue
  };
  template <typename R>
  class TypedQueue : public Queue {
   public:
    void push(R&& r) {
      std::lock_guard<std::mutex> lock(mutex_);
      queued_.push_back(std::move(r));
    }
    void format(std::string& rows) override {
      {
        std::lock_guard<std::mutex> lock(mutex_);
        queued_.swap(formatting_);
      }
      for (auto& r : formatting_) {
        if (complete) complete(r);
        append_row(rows, r);
      }
      formatting_.clear();
    }
    std::function<void(R&)> complete;  // what the row needs beyond the sample (the state's z), at format time

   private:
    std::mutex mutex_;
    std::vector<R> queued_, formatting_;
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
      if constexpr (std::is_same_v<R, StateRecord>)
        q->complete = [e = s->errors](StateRecord& r) { r.z = (*e)(r.x); };
      s->queue = std::move(q);
    }
    return dynamic_cast<TypedQueue<R>*>(s->queue.get());
  }
  void flush();

 private:
  struct Stream {
    std::unique_ptr<CsvStream> csv;
    std::unique_ptr<Queue> queue;
    std::shared_ptr<const TrueErrors> errors;  // state: z of the true state
  };
  Stream* open_locked(const std::string& topic);

  const Scenario& scenario_;
  std::string out_dir_;
  std::mutex mutex_;       // streams_
  std::mutex flush_mutex_;  // one flush at a time
  std::map<std::string, Stream> streams_;  // by topic
  std::string rows_;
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
