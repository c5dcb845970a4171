// The one place where DDS entities are created: participant + transport from the
// scenario, one QoS per topic class, typed writers and readers. See docs/TOPICS.md.
#pragma once

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <thread>
#include <functional>
#include <map>
#include <set>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <string>
#include <vector>

#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantListener.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/DataWriterListener.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/Topic.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <fastdds/dds/core/condition/GuardCondition.hpp>
#include <fastdds/dds/core/condition/StatusCondition.hpp>
#include <fastdds/dds/core/condition/WaitSet.hpp>

#include "common/dds_record_tap.hpp"
#include "common/scenario.hpp"
#include "ncs.h"
#include "ncsPubSubTypes.h"

namespace ncs::dds {

namespace fdds = eprosima::fastdds::dds;

// QoS classes (docs/TOPICS.md):
//  Sample: the loop's signals. Reliable; lockstep KEEP_ALL (lossless, the ring bounds the backlog),
//          realtime KEEP_LAST(history_depth) with a reader deadline of deadline_factor * period.
//  Status: heartbeats and channel statistics. Reliable, TRANSIENT_LOCAL, KEEP_LAST(1).
//  Every writer asserts automatic liveliness with lease dds.liveliness_lease, so a dead peer is seen.
enum class TopicClass { Sample, Status };
// Who reads: the control path wants the latest value (realtime KEEP_LAST(dds.reader_depth)), the
// recorder every sample (KEEP_LAST(dds.history_depth)). Lockstep readers are KEEP_ALL either way.
enum class ReaderRole { Control, Record };

// The QoS of every endpoint of a class (what Participant::writer/reader create; the contract an
// external unit must meet, docs/EXTERNAL.md).
fdds::DataWriterQos writer_qos(const Scenario& s, TopicClass cls, bool data_sharing = true);
fdds::DataReaderQos reader_qos(const Scenario& s, TopicClass cls, ReaderRole role = ReaderRole::Control,
                               bool data_sharing = true);

// Lockstep control-path readers are best-effort (dds.lockstep_control; auto: on the loopback transport).
bool lockstep_best_effort(const Scenario& s);

// The names on the wire: "ncs/<loop>/<signal>" and "ncs::msg::<Type>", or with dds.ros2_names the
// ROS 2 forms "rt/ncs/<loop>/<signal>" and "ncs::msg::dds_::<Type>_" (what rmw maps a ROS 2 topic
// /ncs/<loop>/<signal> of message ncs/msg/<Type> to).
std::string wire_topic(const Scenario& s, const std::string& topic);
std::string type_name(const Scenario& s, const std::string& short_type);

// Topic names: one set per loop, no keys (keys rule data-sharing out).
std::string topic_name(const std::string& loop, const std::string& signal);  // "ncs/<loop>/<signal>"

std::int64_t monotonic_ns();

// What a reader callback may want to know of the sample besides its data: when the middleware
// received it (CLOCK_MONOTONIC [ns], converted from the sample's reception timestamp; the time
// of the take when the stamp is missing or implausible).
struct Received {
  std::int64_t reception_ns{0};
};
namespace detail {
std::int64_t reception_ns(const eprosima::fastrtps::rtps::Time_t& t);
}  // namespace detail

// Monotonic time [ns] after which Writer::flush no longer waits (0: no deadline).
void set_flush_deadline(std::int64_t ns);
std::int64_t flush_deadline_ns();

// Deadline misses are counted only once the run has started (start-up silence is not a miss).
void arm_deadlines();
bool deadlines_armed();

class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Counters a reader keeps from its listener (read from any thread).
// The remote endpoints an endpoint matched now (their GUIDs), so that readiness can ask whose
// endpoint it is (Participant::matched_peer_of) and a start-up failure can name them.
class MatchedPeers {
 public:
  void change(const eprosima::fastrtps::rtps::GUID_t& g, int change) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (change > 0) guids_.insert(g);
    if (change < 0) guids_.erase(g);
  }
  std::vector<eprosima::fastrtps::rtps::GUID_t> guids() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return {guids_.begin(), guids_.end()};
  }

 private:
  mutable std::mutex mutex_;
  std::set<eprosima::fastrtps::rtps::GUID_t> guids_;
};

struct ReaderStatus {
  std::atomic<int> matched{0};
  MatchedPeers writers;  // the writers matched now
  std::atomic<int> alive_writers{0};
  std::atomic<int> lost_writers{0};  // liveliness lost (peer died or hung)
  std::atomic<std::uint64_t> deadline_misses{0};
  std::atomic<std::uint64_t> samples{0};
  // Samples a writer published that this reader never got: the middleware's sample-lost count
  // and the gaps in the writer's sequence numbers (e.g. a KEEP_LAST history that overflowed);
  // both may count the same sample, so lost() is the larger of the two.
  std::atomic<std::uint64_t> lost_reported{0}, lost_seq{0};
  std::uint64_t lost() const { return std::max(lost_reported.load(), lost_seq.load()); }
};

// The names of the participants discovered on the domain, by GUID prefix (filled from discovery;
// a participant that left is forgotten). A control-path reader is ready only once it matched the
// writer of the unit upstream of it (Participant::matched_peer_of): any writer of the topic
// would do otherwise, and a stray or injected writer that matched first made a lockstep unit
// ready before the real upstream writer was matched on the reader's side, so the loop's first
// best-effort sample was dropped ("no input for sample k = 0").
class PeerDirectory : public fdds::DomainParticipantListener {
 public:
  void on_participant_discovery(fdds::DomainParticipant*,
                                eprosima::fastrtps::rtps::ParticipantDiscoveryInfo&& info) override;
  // "" when the participant is unknown.
  std::string name_of(const eprosima::fastrtps::rtps::GuidPrefix_t& prefix) const;
  // Every participant known now, comma-separated.
  std::string names() const;

 private:
  mutable std::mutex mutex_;
  std::map<eprosima::fastrtps::rtps::GuidPrefix_t, std::string> names_;
};

template <typename T>
class Reader;
template <typename T>
class Writer;

// The process's sample worker (dds.dispatch: worker): readers hand their samples to one thread
// that runs the callbacks in arrival order, so the middleware's receive threads never block in a
// node's write.
class Dispatcher {
 public:
  Dispatcher();
  ~Dispatcher();
  void post(const void* owner, std::function<void()> job);
  // Drops the jobs of `owner` not yet run and waits for the one running (reader destruction).
  void forget(const void* owner);

 private:
  void run();
  std::mutex mutex_;
  std::mutex exec_mutex_;
  std::condition_variable cv_;
  std::deque<std::pair<const void*, std::function<void()>>> jobs_;
  bool stop_{false};
  std::thread thread_;
};

// What the participant can poll without knowing the sample type.
class Pollable {
 public:
  virtual ~Pollable() = default;
  virtual void poll() = 0;
};

// dds.dispatch: waitset: one thread of the process waits on a DDS WaitSet holding every reader's
// data-available condition and takes what is waiting (no callback on the middleware's threads).
class WaitSetLoop {
 public:
  WaitSetLoop();
  ~WaitSetLoop();
  void attach(fdds::DataReader* r, Pollable* p);
  // Detaches the reader; returns once a take in progress on it has finished.
  void detach(fdds::DataReader* r);

 private:
  void run();
  fdds::WaitSet ws_;
  fdds::GuardCondition wake_;
  std::mutex mutex_;
  std::map<fdds::Condition*, Pollable*> readers_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

class Participant {
 public:
  // domain: the run's domain id; name shows up in discovery (e.g. "ncs-sensor/loop0").
  // loops_served: how many loops the process serves (dds.dispatch: auto decides on it).
  // identity: the process's identity in the keystore (dds.security, common/dds_security.hpp);
  // required when dds.security.enabled.
  Participant(const Scenario& scenario, int domain, const std::string& name, int loops_served = 1,
              bool publishes_samples = true, const std::string& identity = {});
  ~Participant();
  Participant(const Participant&) = delete;
  Participant& operator=(const Participant&) = delete;

  template <typename T>
  std::unique_ptr<Writer<T>> writer(const std::string& topic, TopicClass cls);
  // on_sample runs on a middleware thread for every sample taken.
  template <typename T>
  std::unique_ptr<Reader<T>> reader(const std::string& topic, TopicClass cls, std::function<void(const T&)> on_sample,
                                    ReaderRole role = ReaderRole::Control) {
    return reader_rx<T>(
        topic, cls, [f = std::move(on_sample)](const T& m, const Received&) { f(m); }, role);
  }
  // The same, the callback also given the sample's reception info.
  template <typename T>
  std::unique_ptr<Reader<T>> reader_rx(const std::string& topic, TopicClass cls,
                                       std::function<void(const T&, const Received&)> on_sample,
                                       ReaderRole role = ReaderRole::Control);

  fdds::DataWriterQos writer_qos(TopicClass cls) const;
  fdds::DataReaderQos reader_qos(TopicClass cls, ReaderRole role = ReaderRole::Control) const;
  fdds::DomainParticipant* raw() { return participant_; }
  // True when one of `peers` belongs to a participant whose name starts with one of
  // `name_prefixes` (our processes are named "ncs-<role>/<loop>", see dds_process.cpp).
  bool matched_peer_of(const MatchedPeers& peers, const std::vector<std::string>& name_prefixes) const;
  // The participant names of `peers` ("?" for one not known), comma-separated; "none" if empty.
  std::string peer_names(const MatchedPeers& peers) const;
  // What the start-up still waits for: readiness checks note an endpoint that is not ready
  // (key: "reader ncs/qbot/command"), and clear the note once it is.
  void note_waiting(const std::string& endpoint, const std::string& what);
  // Every endpoint still waiting, and the participants discovered (authenticated, when secured).
  std::string waiting_report() const;
  bool any_waiting() const;
  // Takes samples waiting in any reader of this participant (see Reader::poll).
  void poll_readers();
  // Non-null when samples are handed to a worker thread (dds.dispatch).
  Dispatcher* dispatcher() { return dispatcher_.get(); }
  // Local recording: every Sample writer created after this appends the rows of what it
  // publishes to `records` (common/dds_record_tap.hpp).
  void record_locally(std::shared_ptr<LocalRecords> records) { local_records_ = std::move(records); }
  // Every writer and reader created after this is first shown to `check` (its topic, and whether
  // it is a writer), which throws for an endpoint the process may not have: the runtime holds the
  // emulator's processes to the role/topic table (dds::check_role_endpoint, dds_contract.hpp).
  void keep_endpoints_to(std::function<void(const std::string& topic, bool writer)> check) {
    endpoint_check_ = std::move(check);
  }

 private:
  fdds::Topic* topic(const std::string& name, const std::string& type_name);
  template <typename PubSub>
  std::string register_type();

  const Scenario& scenario_;
  PeerDirectory directory_;  // outlives participant_ (deleted in the destructor's body)
  mutable std::mutex waiting_mutex_;
  std::map<std::string, std::string> waiting_;  // note_waiting
  bool data_sharing_{true};                     // dds.data_sharing, off when payloads are protected (dds.security)
  fdds::DomainParticipant* participant_{nullptr};
  fdds::Publisher* publisher_{nullptr};
  fdds::Subscriber* subscriber_{nullptr};
  std::mutex mutex_;
  std::vector<fdds::Topic*> topics_;
  std::mutex readers_mutex_;
  std::vector<Pollable*> readers_;
  std::unique_ptr<Dispatcher> dispatcher_;
  std::unique_ptr<WaitSetLoop> waitset_;
  std::shared_ptr<LocalRecords> local_records_;
  std::function<void(const std::string&, bool)> endpoint_check_;  // keep_endpoints_to
  void forget(Pollable* r);

  template <typename T>
  friend class Writer;
  template <typename T>
  friend class Reader;
};

template <typename T>
struct PubSubOf;
#define NCS_PUBSUB(T)                     \
  template <>                             \
  struct PubSubOf<ncs::msg::T> {          \
    using type = ncs::msg::T##PubSubType; \
  };
NCS_PUBSUB(PlantState)
NCS_PUBSUB(RecordAck)
NCS_PUBSUB(Measurement)
NCS_PUBSUB(QuantizedSignal)
NCS_PUBSUB(Command)
NCS_PUBSUB(AppliedInput)
NCS_PUBSUB(Telemetry)
NCS_PUBSUB(ChannelStats)
NCS_PUBSUB(Heartbeat)
NCS_PUBSUB(MediumOffer)
NCS_PUBSUB(MediumOutcome)
#undef NCS_PUBSUB

class WriterListener : public fdds::DataWriterListener {
 public:
  void on_publication_matched(fdds::DataWriter*, const fdds::PublicationMatchedStatus& s) override {
    readers.change(eprosima::fastrtps::rtps::iHandle2GUID(s.last_subscription_handle), s.current_count_change);
    if (s.current_count_change > 0) matched_at_ns = monotonic_ns();
    matched = s.current_count;
  }
  std::atomic<int> matched{0};
  std::atomic<std::int64_t> matched_at_ns{0};  // CLOCK_MONOTONIC of the latest new match
  MatchedPeers readers;                        // the readers matched now
};

template <typename T>
class Writer {
 public:
  Writer(Participant& p, fdds::DataWriter* w) : p_(p), w_(w) {}
  ~Writer() {
    if (!w_) return;
    std::lock_guard<std::mutex> lock(p_.mutex_);
    p_.publisher_->delete_datawriter(w_);
  }
  // Publishes; stamps header.send_stamp_ns when the type has a header. Throws on failure.
  void publish(T& sample) {
    if constexpr (has_header()) sample.header().send_stamp_ns(monotonic_ns());
    if (!w_->write(&sample)) throw Error("DDS write failed on topic " + w_->get_topic()->get_name());
    if (tap_) tap_(sample);  // local recording (recording.collect: local)
  }
  int matched() const { return listener_.matched.load(); }
  std::int64_t matched_at_ns() const { return listener_.matched_at_ns.load(); }
  const MatchedPeers& matched_readers() const { return listener_.readers; }
  std::string topic() const { return w_ ? w_->get_topic()->get_name() : std::string(); }
  Participant& participant() const { return p_; }
  // Blocks until every reliable reader acknowledged (used before exiting so nothing is lost), at
  // most `seconds` and never past the process's flush deadline (set_flush_deadline), so a
  // process serving many loops does not wait once per loop for a reader that is gone.
  void flush(double seconds) {
    const std::int64_t deadline = flush_deadline_ns();
    if (deadline > 0) seconds = std::min(seconds, static_cast<double>(deadline - monotonic_ns()) * 1e-9);
    if (seconds > 0) w_->wait_for_acknowledgments(eprosima::fastrtps::Duration_t(seconds));
  }
  WriterListener& listener() { return listener_; }

 private:
  static constexpr bool has_header() {
    return !std::is_same_v<T, ncs::msg::ChannelStats> && !std::is_same_v<T, ncs::msg::Heartbeat> &&
           !std::is_same_v<T, ncs::msg::RecordAck>;
  }
  Participant& p_;
  fdds::DataWriter* w_;
  WriterListener listener_;
  std::function<void(const T&)> tap_;
  friend class Participant;
};

template <typename T>
class Reader : public fdds::DataReaderListener, public Pollable {
 public:
  Reader(Participant& p, std::function<void(const T&, const Received&)> cb) : p_(p), cb_(std::move(cb)) {}
  ~Reader() override {
    p_.forget(this);
    if (auto* d = p_.dispatcher()) d->forget(this);
    if (r_ && p_.waitset_) p_.waitset_->detach(r_);
    if (r_) {
      r_->set_listener(nullptr);
      std::lock_guard<std::mutex> lock(p_.mutex_);
      p_.subscriber_->delete_datareader(r_);
    }
  }
  // Fast DDS calls this holding the reader's own lock, and a poll (below) takes that lock inside
  // take_mutex_: waiting here for take_mutex_ would close the circle (the main thread's poll
  // waiting for the reader's lock, the middleware's thread for take_mutex_: a hang seen in
  // CI). So a middleware thread never waits: a poll holds take_mutex_ and takes this sample.
  void on_data_available(fdds::DataReader* reader) override {
    std::unique_lock<std::mutex> lock(take_mutex_, std::try_to_lock);
    if (!lock.owns_lock()) {
      missed_ = true;  // the poll that holds it takes again before it returns
      return;
    }
    take_all(reader);
  }
  std::string topic() const { return r_ ? r_->get_topicdescription()->get_name() : std::string(); }
  Participant& participant() const { return p_; }
  // Takes what is waiting without a notification (a safety net: the process runtime calls it
  // every few milliseconds, so a coalesced data-available notification cannot stall a loop; and
  // dds.dispatch: waitset's thread). Never blocks on a middleware thread that is taking.
  // After a pass it looks again (get_unread_count takes the reader's lock: a delivery that was
  // turned away meanwhile is seen), a few passes at most (the next poll takes the rest).
  void poll() override {
    if (!r_) return;
    for (int pass = 0; pass < 4; ++pass) {
      if (!missed_ && r_->get_unread_count() == 0) return;
      std::unique_lock<std::mutex> lock(take_mutex_, std::try_to_lock);
      if (!lock.owns_lock()) return;  // a middleware thread is taking (it holds the reader's lock)
      missed_ = false;
      take_all(r_);
    }
  }
  void on_subscription_matched(fdds::DataReader*, const fdds::SubscriptionMatchedStatus& s) override {
    status.writers.change(eprosima::fastrtps::rtps::iHandle2GUID(s.last_publication_handle), s.current_count_change);
    status.matched = s.current_count;
  }
  void on_sample_lost(fdds::DataReader*, const fdds::SampleLostStatus& s) override {
    if (s.total_count_change > 0) status.lost_reported += static_cast<std::uint64_t>(s.total_count_change);
  }
  void on_requested_deadline_missed(fdds::DataReader*, const fdds::RequestedDeadlineMissedStatus&) override {
    if (deadlines_armed()) status.deadline_misses++;
  }
  void on_liveliness_changed(fdds::DataReader*, const fdds::LivelinessChangedStatus& s) override {
    status.alive_writers = s.alive_count;
    if (s.not_alive_count_change > 0) status.lost_writers += s.not_alive_count_change;
  }
  ReaderStatus status;

 private:
  // Under take_mutex_: every waiting sample to the callback (or the dispatcher).
  void take_all(fdds::DataReader* reader) {
    fdds::SampleInfo info;
    while (reader->take_next_sample(&sample_, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data) continue;
      status.samples++;
      {
        // Per writer: several writers may publish on one topic (a stray or injected one must
        // not make the real writer's sequence look like a gap). A new writer starts at 1.
        const auto& id = info.sample_identity;
        const std::uint64_t seq = id.sequence_number().to64long();
        std::uint64_t& last = last_seq_[id.writer_guid()];
        if (seq > last + 1) status.lost_seq += seq - last - 1;
        if (seq > last) last = seq;
      }
      const Received rx{detail::reception_ns(info.reception_timestamp)};
      if (auto* d = p_.dispatcher()) {
        d->post(this, [this, s = sample_, rx] { cb_(s, rx); });
        continue;
      }
      cb_(sample_, rx);
    }
  }
  Participant& p_;
  std::function<void(const T&, const Received&)> cb_;
  fdds::DataReader* r_{nullptr};
  std::mutex take_mutex_;
  std::atomic<bool> missed_{false};  // a middleware thread found take_mutex_ held by a poll
  T sample_;
  std::map<eprosima::fastrtps::rtps::GUID_t, std::uint64_t> last_seq_;  // per writer, under take_mutex_
  friend class Participant;
};

template <typename PubSub>
std::string Participant::register_type() {
  fdds::TypeSupport type(new PubSub());
  if (scenario_.dds.ros2_names) {  // "ncs::msg::PlantState" -> "ncs::msg::dds_::PlantState_"
    const std::string n = type.get_type_name();
    type->setName(type_name(scenario_, n.substr(n.rfind(':') + 1)).c_str());
  }
  const std::string name = type.get_type_name();
  std::lock_guard<std::mutex> lock(mutex_);
  if (!participant_->find_type(name)) type.register_type(participant_);
  return name;
}

template <typename T>
std::unique_ptr<Writer<T>> Participant::writer(const std::string& topic_name, TopicClass cls) {
  if (endpoint_check_) endpoint_check_(topic_name, true);
  const std::string type = register_type<typename PubSubOf<T>::type>();
  fdds::Topic* t = topic(topic_name, type);
  auto w = std::make_unique<Writer<T>>(*this, nullptr);
  std::lock_guard<std::mutex> lock(mutex_);
  w->w_ = publisher_->create_datawriter(t, writer_qos(cls), &w->listener_, fdds::StatusMask::publication_matched());
  if (!w->w_) throw Error("cannot create DDS writer on topic " + topic_name);
  if (local_records_ && cls == TopicClass::Sample) w->tap_ = record_tap<T>(*local_records_, topic_name);
  return w;
}

template <typename T>
std::unique_ptr<Reader<T>> Participant::reader_rx(const std::string& topic_name, TopicClass cls,
                                                  std::function<void(const T&, const Received&)> on_sample,
                                                  ReaderRole role) {
  if (endpoint_check_) endpoint_check_(topic_name, false);
  const std::string type = register_type<typename PubSubOf<T>::type>();
  fdds::Topic* t = topic(topic_name, type);
  auto r = std::make_unique<Reader<T>>(*this, std::move(on_sample));
  std::lock_guard<std::mutex> lock(mutex_);
  // With a WaitSet the listener keeps every status but data-available (the WaitSet's thread takes).
  const fdds::StatusMask mask =
      waitset_ ? fdds::StatusMask::all() >> fdds::StatusMask::data_available() : fdds::StatusMask::all();
  r->r_ = subscriber_->create_datareader(t, reader_qos(cls, role), r.get(), mask);
  if (!r->r_) throw Error("cannot create DDS reader on topic " + topic_name);
  if (waitset_) waitset_->attach(r->r_, r.get());
  std::lock_guard<std::mutex> rl(readers_mutex_);
  readers_.push_back(r.get());
  return r;
}

// Copies between Eigen vectors and bounded IDL sequences.
template <typename Seq>
void to_seq(const Eigen::VectorXd& v, Seq& out) {
  out.assign(v.data(), v.data() + v.size());
}
template <typename Seq>
Eigen::VectorXd from_seq(const Seq& s) {
  return Eigen::Map<const Eigen::VectorXd>(s.data(), static_cast<Eigen::Index>(s.size()));
}

}  // namespace ncs::dds
