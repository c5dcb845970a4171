#include "common/monotonic.hpp"
#include "common/dds_participant.hpp"

#include "common/dds_security.hpp"

#include <algorithm>
#include <cstdlib>
#include <ctime>
#include <fstream>
#include <regex>
#include <sstream>

#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/log/Log.hpp>
#include <fastdds/rtps/attributes/ServerAttributes.h>
#include <fastdds/rtps/transport/UDPv4TransportDescriptor.h>
#include <fastdds/rtps/transport/shared_mem/SharedMemTransportDescriptor.h>
#include <fastrtps/utils/IPLocator.h>

namespace ncs::dds {

using eprosima::fastrtps::rtps::IPLocator;
using eprosima::fastrtps::rtps::Locator_t;

std::string topic_name(const std::string& loop, const std::string& signal) { return "ncs/" + loop + "/" + signal; }
std::string wire_topic(const Scenario& s, const std::string& topic) { return s.dds.ros2_names ? "rt/" + topic : topic; }
std::string type_name(const Scenario& s, const std::string& short_type) {
  return s.dds.ros2_names ? "ncs::msg::dds_::" + short_type + "_" : "ncs::msg::" + short_type;
}

std::int64_t monotonic_ns() { return ncs::monotonic_ns(); }

namespace detail {
// Fast DDS stamps receptions with the system clock: shift it onto the monotonic clock. A stamp
// that is missing or implausible (clock stepped) falls back to the time of the take.
std::int64_t reception_ns(const eprosima::fastrtps::rtps::Time_t& t) {
  timespec rt{};
  clock_gettime(CLOCK_REALTIME, &rt);
  const std::int64_t now_mono = monotonic_ns();
  const std::int64_t now_real = static_cast<std::int64_t>(rt.tv_sec) * 1000000000LL + rt.tv_nsec;
  const std::int64_t stamp = static_cast<std::int64_t>(t.seconds()) * 1000000000LL + t.nanosec();
  const std::int64_t age = now_real - stamp;
  return (t.seconds() > 0 && age >= 0 && age < 10000000000LL) ? now_mono - age : now_mono;
}
}  // namespace detail

namespace {
std::atomic<std::int64_t> g_flush_deadline_ns{0};
}  // namespace
void set_flush_deadline(std::int64_t ns) { g_flush_deadline_ns = ns; }
std::int64_t flush_deadline_ns() { return g_flush_deadline_ns.load(); }

namespace {
std::atomic<bool> g_deadlines_armed{false};
}  // namespace
void arm_deadlines() { g_deadlines_armed = true; }
bool deadlines_armed() { return g_deadlines_armed.load(); }

namespace {

Locator_t udp_locator(const std::string& ip, std::uint32_t port) {
  Locator_t l;
  l.kind = LOCATOR_KIND_UDPv4;
  IPLocator::setIPv4(l, ip);
  l.port = port;
  return l;
}

// loopback: shared memory + UDPv4 bound to 127.0.0.1 only; discovery by unicast to the
// well-known ports of participant ids 0..participant_range-1 on 127.0.0.1; no multicast at all.
void loopback_transport(fdds::DomainParticipantQos& q, const DdsConfig& c) {
  q.transport().use_builtin_transports = false;
  if (c.shared_memory) {
    auto shm = std::make_shared<eprosima::fastdds::rtps::SharedMemTransportDescriptor>();
    shm->segment_size(2 * 1024 * 1024);
    q.transport().user_transports.push_back(shm);
  }
  auto udp = std::make_shared<eprosima::fastdds::rtps::UDPv4TransportDescriptor>();
  udp->interfaceWhiteList.push_back("127.0.0.1");
  udp->maxInitialPeersRange = static_cast<std::uint32_t>(c.participant_range);
  q.transport().user_transports.push_back(udp);

  auto& b = q.wire_protocol().builtin;
  b.initialPeersList.clear();
  b.initialPeersList.push_back(udp_locator("127.0.0.1", 0));  // port 0: every participant id in range
  b.metatrafficMulticastLocatorList.clear();
  b.metatrafficUnicastLocatorList.clear();
  b.metatrafficUnicastLocatorList.push_back(udp_locator("127.0.0.1", 0));
  q.wire_protocol().default_unicast_locator_list.clear();
  q.wire_protocol().default_multicast_locator_list.clear();
  b.avoid_builtin_multicast = true;
}

// The participant profile of a Fast DDS XML file to use: the one with is_default_profile="true",
// else the only one. Throws naming the file otherwise.
std::string default_participant_profile(const std::string& file) {
  std::ifstream in(file);
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string text = ss.str();
  const std::regex participant(R"re(<participant\b([^>]*)>)re");
  const std::regex name_attr(R"re(profile_name\s*=\s*"([^"]*)")re");
  const std::regex default_attr(R"re(is_default_profile\s*=\s*"true")re");
  std::vector<std::string> names;
  for (std::sregex_iterator it(text.begin(), text.end(), participant), end; it != end; ++it) {
    const std::string attrs = (*it)[1];
    std::smatch m;
    if (!std::regex_search(attrs, m, name_attr)) continue;
    if (std::regex_search(attrs, default_attr)) return m[1];
    names.push_back(m[1]);
  }
  if (names.size() == 1) return names[0];
  throw Error("dds.profiles_file: '" + file +
              "': expected one <participant profile_name=...> or one with "
              "is_default_profile=\"true\", found " +
              std::to_string(names.size()) + " without a default");
}

// discovery-server: clients of `fastdds discovery -i 0 -l IP -p PORT`.
void discovery_server_transport(fdds::DomainParticipantQos& q, const DdsConfig& c) {
  const auto colon = c.discovery_server.rfind(':');
  if (colon == std::string::npos)
    throw Error("dds.discovery_server: expected IP:PORT, got '" + c.discovery_server + "'");
  const std::string ip = c.discovery_server.substr(0, colon);
  const auto port = static_cast<std::uint32_t>(std::stoul(c.discovery_server.substr(colon + 1)));
  eprosima::fastdds::rtps::RemoteServerAttributes server;
  eprosima::fastdds::rtps::get_server_client_default_guidPrefix(0, server.guidPrefix);
  server.metatrafficUnicastLocatorList.push_back(udp_locator(ip, port));
  auto& d = q.wire_protocol().builtin.discovery_config;
  d.discoveryProtocol = eprosima::fastrtps::rtps::DiscoveryProtocol_t::CLIENT;
  d.m_DiscoveryServers.push_back(server);
}

// The participant's QoS from dds.*: the user's profiles file or dds.transport, and the leases.
fdds::DomainParticipantQos participant_qos(const DdsConfig& c, const std::string& name) {
  auto* factory = fdds::DomainParticipantFactory::get_instance();
  // dds.profiles_file: the user's Fast DDS XML profiles; its default participant profile (and
  // with it its transports and discovery) is used as it is, instead of dds.transport.
  // NCS_FASTDDS_LOG=warning|info: the middleware's own log at that verbosity (a diagnosis aid,
  // e.g. of the security handshake; default: its errors only).
  if (const char* v = std::getenv("NCS_FASTDDS_LOG")) {
    const std::string level = v;
    if (level == "warning") fdds::Log::SetVerbosity(fdds::Log::Warning);
    if (level == "info") fdds::Log::SetVerbosity(fdds::Log::Info);
  }
  fdds::DomainParticipantQos q = factory->get_default_participant_qos();
  if (!c.profiles_file.empty()) {
    if (factory->load_XML_profiles_file(c.profiles_file) != ReturnCode_t::RETCODE_OK)
      throw Error("dds.profiles_file: cannot load Fast DDS XML profiles from '" + c.profiles_file +
                  "' (expected a readable Fast DDS 2.9 <profiles> file)");
    // Fast DDS 2.9 keeps the default participant QoS it read at start-up: take the file's
    // profile by its name instead.
    const std::string profile = default_participant_profile(c.profiles_file);
    if (factory->get_participant_qos_from_profile(profile, q) != ReturnCode_t::RETCODE_OK)
      throw Error("dds.profiles_file: '" + c.profiles_file + "' has no usable participant profile '" + profile + "'");
  }
  q.name(name);
  if (c.profiles_file.empty()) switch (c.transport) {
      case Transport::Loopback: loopback_transport(q, c); break;
      case Transport::Udp:       // Fast DDS defaults: multicast discovery on every interface
        if (!c.shared_memory) {  // UDP only: what crosses between hosts even when they share /dev/shm
          q.transport().use_builtin_transports = false;
          q.transport().user_transports.push_back(
              std::make_shared<eprosima::fastdds::rtps::UDPv4TransportDescriptor>());
        }
        break;
      case Transport::DiscoveryServer: discovery_server_transport(q, c); break;
    }
  // Lease of the participant itself: infinite. Fast DDS 2.9.1 (Debian keeps its assertions) aborts
  // in PDP::check_remote_participant_liveliness when a remote participant's lease timer fires while
  // that participant is being removed (it left): the callback runs on the cleared proxy
  // (assert GUID_t::unknown() != m_guid). With 25 participants leaving at the end of a 4-loop run
  // this aborted the recorder in 3 of 8 runs. With no lease timer there is no race. A dead peer is
  // still seen: every writer has an automatic liveliness lease (dds.liveliness_lease, kept by the
  // writer liveliness protocol, not by this lease), readers have deadlines, and the launcher watches
  // every process; a killed participant merely stays in the others' discovery until the run ends.
  q.wire_protocol().builtin.discovery_config.leaseDuration = eprosima::fastrtps::c_TimeInfinite;
  q.wire_protocol().builtin.discovery_config.leaseDuration_announcementperiod =
      eprosima::fastrtps::Duration_t(c.liveliness_lease / 2);
  return q;
}

}  // namespace

Participant::Participant(const Scenario& scenario, int domain, const std::string& name, int loops_served,
                         bool publishes_samples, const std::string& identity)
    : scenario_(scenario) {
  if (domain < 0 || domain > 232) throw Error("DDS domain must be 0..232, got " + std::to_string(domain));
  auto* factory = fdds::DomainParticipantFactory::get_instance();
  const DdsConfig& c = scenario.dds;
  fdds::DomainParticipantQos q = participant_qos(c, name);
  const SecurityConfig& sec = c.security;
  const bool secure = sec.enabled.value_or(false);
  data_sharing_ = c.data_sharing;
  if (secure) {
    apply_security(q, sec, identity);
    // Data-sharing hands the reader the writer's plain sample in a shared-memory pool, past the
    // payload protection: off whenever payloads are signed or encrypted (docs/SECURITY.md).
    if (sec.protection != "none") data_sharing_ = false;
  }
  // The listener hears participant discovery only (StatusMask::none(): every endpoint status
  // stays with the endpoints' own listeners).
  participant_ =
      factory->create_participant(static_cast<fdds::DomainId_t>(domain), q, &directory_, fdds::StatusMask::none());
  if (!participant_ && secure) {
    const IdentityFiles f = identity_files(sec, identity);
    throw Error("cannot create the secured DDS participant '" + name + "' (identity '" + identity +
                "'): Fast DDS refused its credentials: " + f.identity_certificate + ", " + f.private_key + ", " +
                f.permissions + " against " + f.identity_ca + ", " + f.permissions_ca + " and " + f.governance +
                " (expired, tampered or signed by another CA? `tools/ncs keys SCENARIO --check` names the file)");
  }
  if (!participant_) throw Error("cannot create DDS participant '" + name + "' on domain " + std::to_string(domain));
  // auto: a lockstep process serving several loops (per-role layout) publishes from a worker;
  // from the listener threads such processes stalled until max_blocking_time and failed the run
  // ("DDS write failed", 16 loops per-role, 3 runs of 3), with the worker they did not (3 of 3).
  // One loop per process keeps the listener: 26 % more steps/s than through a worker. The
  // recorder publishes no samples (nothing to block on) and keeps its listeners.
  if (c.dispatch == "worker" ||
      (c.dispatch == "auto" && scenario.clock.mode == ClockMode::Lockstep && loops_served > 1 && publishes_samples))
    dispatcher_ = std::make_unique<Dispatcher>();
  else if (c.dispatch == "waitset")
    waitset_ = std::make_unique<WaitSetLoop>();
  publisher_ = participant_->create_publisher(fdds::PUBLISHER_QOS_DEFAULT);
  subscriber_ = participant_->create_subscriber(fdds::SUBSCRIBER_QOS_DEFAULT);
  if (!publisher_ || !subscriber_) throw Error("cannot create DDS publisher/subscriber for '" + name + "'");
}

void PeerDirectory::on_participant_discovery(fdds::DomainParticipant*,
                                             eprosima::fastrtps::rtps::ParticipantDiscoveryInfo&& info) {
  using S = eprosima::fastrtps::rtps::ParticipantDiscoveryInfo::DISCOVERY_STATUS;
  std::lock_guard<std::mutex> lock(mutex_);
  const auto& prefix = info.info.m_guid.guidPrefix;
  if (info.status == S::REMOVED_PARTICIPANT || info.status == S::DROPPED_PARTICIPANT)
    names_.erase(prefix);
  else
    names_[prefix] = info.info.m_participantName.to_string();
}

std::string PeerDirectory::name_of(const eprosima::fastrtps::rtps::GuidPrefix_t& prefix) const {
  std::lock_guard<std::mutex> lock(mutex_);
  const auto it = names_.find(prefix);
  return it == names_.end() ? std::string() : it->second;
}

std::string PeerDirectory::names() const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::string s;
  for (const auto& [prefix, name] : names_) s += (s.empty() ? "" : ", ") + name;
  return s.empty() ? "none" : s;
}

namespace {
std::string name_of_guid(fdds::DomainParticipant* own, const PeerDirectory& dir,
                         const eprosima::fastrtps::rtps::GUID_t& g) {
  // An endpoint of this very participant (a process serving several roles' topics) is its own.
  if (own && g.guidPrefix == own->guid().guidPrefix) return own->get_qos().name().to_string();
  return dir.name_of(g.guidPrefix);
}
}  // namespace

bool Participant::matched_peer_of(const MatchedPeers& peers, const std::vector<std::string>& name_prefixes) const {
  for (const auto& g : peers.guids()) {
    const std::string name = name_of_guid(participant_, directory_, g);
    for (const auto& p : name_prefixes)
      if (!name.empty() && name.compare(0, p.size(), p) == 0) return true;
  }
  return false;
}

std::string Participant::peer_names(const MatchedPeers& peers) const {
  std::string s;
  for (const auto& g : peers.guids()) {
    const std::string name = name_of_guid(participant_, directory_, g);
    s += (s.empty() ? "" : ", ") + (name.empty() ? std::string("?") : name);
  }
  return s.empty() ? "none" : s;
}

bool Participant::any_waiting() const {
  std::lock_guard<std::mutex> lock(waiting_mutex_);
  return !waiting_.empty();
}

void Participant::note_waiting(const std::string& endpoint, const std::string& what) {
  std::lock_guard<std::mutex> lock(waiting_mutex_);
  if (what.empty())
    waiting_.erase(endpoint);
  else
    waiting_[endpoint] = what;
}

std::string Participant::waiting_report() const {
  std::string s;
  {
    std::lock_guard<std::mutex> lock(waiting_mutex_);
    for (const auto& [endpoint, what] : waiting_) s += (s.empty() ? "" : "; ") + endpoint + " " + what;
  }
  return (s.empty() ? std::string("no endpoint waiting (peers' heartbeats)") : s) +
         "; participants discovered: " + directory_.names();
}

Participant::~Participant() {
  waitset_.reset();  // before the readers it may still hold go
  if (!participant_) return;
  participant_->delete_contained_entities();
  fdds::DomainParticipantFactory::get_instance()->delete_participant(participant_);
}

WaitSetLoop::WaitSetLoop() {
  ws_.attach_condition(wake_);
  thread_ = std::thread([this] { run(); });
}

WaitSetLoop::~WaitSetLoop() {
  stop_ = true;
  wake_.set_trigger_value(true);
  thread_.join();
}

void WaitSetLoop::attach(fdds::DataReader* r, Pollable* p) {
  fdds::StatusCondition& c = r->get_statuscondition();
  c.set_enabled_statuses(fdds::StatusMask::data_available());
  std::lock_guard<std::mutex> lock(mutex_);
  readers_[&c] = p;
  ws_.attach_condition(c);
}

void WaitSetLoop::detach(fdds::DataReader* r) {
  std::lock_guard<std::mutex> lock(mutex_);  // not while run() takes
  fdds::StatusCondition& c = r->get_statuscondition();
  ws_.detach_condition(c);
  readers_.erase(&c);
}

void WaitSetLoop::run() {
  fdds::ConditionSeq active;
  while (!stop_) {
    // A timeout too: a reader attached while waiting is seen within it (and a missed trigger).
    ws_.wait(active, eprosima::fastrtps::Duration_t(0, 50000000));
    std::lock_guard<std::mutex> lock(mutex_);
    for (fdds::Condition* c : active) {
      auto it = readers_.find(c);
      if (it != readers_.end()) it->second->poll();
    }
  }
}

Dispatcher::Dispatcher() : thread_([this] { run(); }) {}

Dispatcher::~Dispatcher() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  cv_.notify_one();
  thread_.join();
}

void Dispatcher::post(const void* owner, std::function<void()> job) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    jobs_.emplace_back(owner, std::move(job));
  }
  cv_.notify_one();
}

void Dispatcher::forget(const void* owner) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    jobs_.erase(std::remove_if(jobs_.begin(), jobs_.end(), [&](const auto& j) { return j.first == owner; }),
                jobs_.end());
  }
  std::lock_guard<std::mutex> wait_running(exec_mutex_);
}

void Dispatcher::run() {
  std::unique_lock<std::mutex> lock(mutex_);
  while (true) {
    cv_.wait(lock, [&] { return stop_ || !jobs_.empty(); });
    if (stop_) return;
    std::unique_lock<std::mutex> exec(exec_mutex_);
    auto job = std::move(jobs_.front().second);
    jobs_.pop_front();
    lock.unlock();
    job();
    exec.unlock();
    lock.lock();
  }
}

void Participant::poll_readers() {
  std::lock_guard<std::mutex> lock(readers_mutex_);
  for (auto* r : readers_) r->poll();
}

void Participant::forget(Pollable* r) {
  std::lock_guard<std::mutex> lock(readers_mutex_);
  readers_.erase(std::remove(readers_.begin(), readers_.end(), r), readers_.end());
}

fdds::Topic* Participant::topic(const std::string& name, const std::string& type_name) {
  std::lock_guard<std::mutex> lock(mutex_);
  for (auto* t : topics_)
    if (t->get_name() == wire_topic(scenario_, name)) return t;
  fdds::Topic* t = participant_->create_topic(wire_topic(scenario_, name), type_name, fdds::TOPIC_QOS_DEFAULT);
  if (!t) throw Error("cannot create DDS topic " + wire_topic(scenario_, name) + " of type " + type_name);
  topics_.push_back(t);
  return t;
}

namespace {
eprosima::fastrtps::rtps::MemoryManagementPolicy_t history_memory_policy(const std::string& m) {
  using namespace eprosima::fastrtps::rtps;
  if (m == "preallocated") return PREALLOCATED_MEMORY_MODE;
  if (m == "dynamic") return DYNAMIC_RESERVE_MEMORY_MODE;
  if (m == "dynamic-reusable") return DYNAMIC_REUSABLE_MEMORY_MODE;
  return PREALLOCATED_WITH_REALLOC_MEMORY_MODE;
}

// What readers and writers share beyond the class's history and durability: data sharing
// (never for Status), preallocated payloads (no allocation per sample for bounded types) and,
// in real time, the deadline of Sample topics (offered = requested: a reader may not ask for more
// than is offered).
template <typename Qos>
void endpoint_qos(Qos& q, TopicClass cls, const Scenario& s, bool data_sharing) {
  q.data_sharing().automatic();
  if (!data_sharing || cls == TopicClass::Status) q.data_sharing().off();
  q.endpoint().history_memory_policy = history_memory_policy(s.dds.history_memory);
  if (cls == TopicClass::Sample && (s.dds.history_memory == "dynamic" || s.dds.history_memory == "dynamic-reusable"))
    q.data_sharing().off();  // data-sharing needs a preallocated pool
  if (cls == TopicClass::Sample && s.clock.mode == ClockMode::Realtime)
    q.deadline().period = eprosima::fastrtps::Duration_t(s.dds.deadline_factor * s.clock.period);
}

template <typename Qos>
void common_qos(Qos& q, TopicClass cls, const Scenario& s, bool data_sharing) {
  endpoint_qos(q, cls, s, data_sharing && s.dds.data_sharing);
  q.reliability().kind = fdds::RELIABLE_RELIABILITY_QOS;
  q.liveliness().kind = fdds::AUTOMATIC_LIVELINESS_QOS;
  q.liveliness().lease_duration = eprosima::fastrtps::Duration_t(s.dds.liveliness_lease);
  q.liveliness().announcement_period = eprosima::fastrtps::Duration_t(s.dds.liveliness_lease / 3);
  if (cls == TopicClass::Status) {
    q.durability().kind = fdds::TRANSIENT_LOCAL_DURABILITY_QOS;
    q.history().kind = fdds::KEEP_LAST_HISTORY_QOS;
    q.history().depth = 1;
    return;
  }
  q.durability().kind = fdds::VOLATILE_DURABILITY_QOS;
  if (s.clock.mode == ClockMode::Lockstep) {
    q.history().kind = fdds::KEEP_ALL_HISTORY_QOS;
    q.resource_limits().max_samples = 256;
    q.resource_limits().allocated_samples = 16;
  } else {
    q.history().kind = fdds::KEEP_LAST_HISTORY_QOS;
    q.history().depth = s.dds.history_depth;
  }
}
}  // namespace

bool lockstep_best_effort(const Scenario& s) {
  if (s.dds.lockstep_control == "auto") return s.dds.transport == Transport::Loopback && s.dds.profiles_file.empty();
  return s.dds.lockstep_control == "best-effort";
}

fdds::DataWriterQos Participant::writer_qos(TopicClass cls) const {
  return dds::writer_qos(scenario_, cls, data_sharing_);
}
fdds::DataReaderQos Participant::reader_qos(TopicClass cls, ReaderRole role) const {
  return dds::reader_qos(scenario_, cls, role, data_sharing_);
}

fdds::DataWriterQos writer_qos(const Scenario& scenario_, TopicClass cls, bool data_sharing) {
  fdds::DataWriterQos q = fdds::DATAWRITER_QOS_DEFAULT;
  common_qos(q, cls, scenario_, data_sharing);
  q.reliability().max_blocking_time = eprosima::fastrtps::Duration_t(scenario_.clock.step_timeout);
  q.publish_mode().kind = scenario_.dds.publish_mode == "async" && cls == TopicClass::Sample
                              ? fdds::ASYNCHRONOUS_PUBLISH_MODE
                              : fdds::SYNCHRONOUS_PUBLISH_MODE;
  // Plain CDR (XCDR1) for the @final types of idl/ncs.idl, stated explicitly: what another vendor's
  // writers must offer too, our readers accept XCDR1 only (the default; docs/EXTERNAL.md).
  q.representation().m_value = {fdds::XCDR_DATA_REPRESENTATION};
  // Lockstep keeps every sample until each reader acknowledged it, and readers acknowledge
  // when the writer asks (heartbeat): ask often enough that the 256-sample history never fills
  // (the default 3 s is 3600 steps at this rate; small samples carry no piggybacked heartbeat).
  if (cls == TopicClass::Sample && scenario_.clock.mode == ClockMode::Lockstep)
    q.reliable_writer_qos().times.heartbeatPeriod = eprosima::fastrtps::Duration_t(0.02);
  return q;
}

fdds::DataReaderQos reader_qos(const Scenario& scenario_, TopicClass cls, ReaderRole role, bool data_sharing) {
  fdds::DataReaderQos q = fdds::DATAREADER_QOS_DEFAULT;
  common_qos(q, cls, scenario_, data_sharing);
  // Status topics have one instance that every process of the loop writes (the heartbeats; a
  // writer keeps its latest only). A reader keeps more than one: with KEEP_LAST 1, a sample not
  // yet taken was replaced by the next process's (a WaitSet dispatch takes later than a listener,
  // and two writers' deliveries can meet in a listener too): the recorder lost the plant's DONE
  // and waited for it until the launcher gave up (CI, dds.dispatch: waitset). Matching is not
  // affected (history is not a matched QoS).
  if (cls == TopicClass::Status) q.history().depth = 32;
  // Real time: the control path acts on the latest sample; a backlog would only add latency.
  if (cls == TopicClass::Sample && scenario_.clock.mode == ClockMode::Realtime && role == ReaderRole::Control) {
    q.history().depth = scenario_.dds.reader_depth;
    if (!scenario_.dds.reliable_control) q.reliability().kind = fdds::BEST_EFFORT_RELIABILITY_QOS;
  }
  // Lockstep: the loop is strictly sequential (one sample per topic and step, the next one only
  // after the whole ring has answered), so a control reader cannot be overrun; best-effort saves
  // the acknowledgment traffic. A lost sample stops the loop at clock.step_timeout.
  if (cls == TopicClass::Sample && scenario_.clock.mode == ClockMode::Lockstep && role == ReaderRole::Control &&
      lockstep_best_effort(scenario_))
    q.reliability().kind = fdds::BEST_EFFORT_RELIABILITY_QOS;
  return q;
}

}  // namespace ncs::dds
