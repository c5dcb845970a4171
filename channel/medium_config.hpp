// The configuration of a shared network medium (scenario `networks:`, docs/NETWORKS.md): its bit rate,
// per-frame overhead, queue and MAC, with one field list (common/config_archive.hpp).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "common/config_archive.hpp"

namespace ncs {

// fifo: switched, first come first served; priority: CAN-style arbitration (lower value wins);
// tdma: a cycle of slots, each owned by one channel; csma: carrier sense, collisions, random backoff;
// round_robin: a token visits the channels in cycle order, its holder sends one frame; fdma: each
// channel sends on bands of its own, a share of the bit rate, without waiting for the others;
// switched: full-duplex links from each port into a store-and-forward switch, output queues per port.
enum class MacKind { Fifo, Priority, Tdma, Csma, RoundRobin, Fdma, Switched };

MacKind parse_mac_kind(const std::string& s);  // throws std::invalid_argument listing the names
std::string to_string(MacKind m);

struct MediumConfig {
  MacKind mac{MacKind::Fifo};
  double bit_rate{125000.0};      // [bit/s]
  long overhead_bits{47};         // header bits per frame (47: CAN 2.0A data frame without stuffing)
  long queue{16};                 // frames waiting for the medium (all channels); a full queue drops the frame
  // tdma
  double slot{0.0};               // slot length [s] (> 0 for tdma)
  // tdma: slot owners in cycle order; round_robin: the token's visits in cycle order; fdma: band
  // owners (bit_rate / size each). "LOOP.uplink" / "LOOP.downlink"; empty: every attached channel once.
  std::vector<std::string> schedule;
  // csma
  double propagation{1e-6};       // [s] a start within this time of another's start collides
  double backoff_slot{0.0};       // [s] backoff unit (0: the shortest frame, (overhead_bits + 1) / bit_rate)
  long max_attempts{16};          // a frame that collided this many times is dropped
  std::uint64_t seed{1};          // the backoff stream
  // switched
  double switch_latency{5e-6};    // [s] from a frame's last bit in to its output queue
  bool shared_buffer{false};      // `queue` bounds all output ports together (else each port)

  template <typename Archive>
  void Serialize(Archive* a) {
    a->Visit(NCS_NVP(mac).doc("fifo, priority, tdma, csma, round_robin, fdma or switched").text_as(parse_mac_kind, [](const MacKind& m) { return to_string(m); }));
    a->Visit(NCS_NVP(bit_rate).doc("[bit/s] of the medium").check([](const double& v) {
      return expect(v >= 1 && v <= 1e12, "expected 1 <= bit_rate <= 1e12 bit/s, got " + config_number(v));
    }));
    a->Visit(NCS_NVP(overhead_bits).doc("header bits per frame (47: CAN 2.0A, ~500: UDP over Ethernet)").check([](const long& v) {
      return expect(v >= 0 && v <= 100000, "expected 0..100000 bits, got " + std::to_string(v));
    }));
    a->Visit(NCS_NVP(queue).doc("frames that may wait for the medium (all channels); a full queue drops").check([](const long& v) {
      return expect(v >= 1 && v <= 1000000, "expected 1..1000000 frames, got " + std::to_string(v));
    }));
    a->Visit(NCS_NVP(slot).doc("tdma: slot length [s]").check([this](const double& v) {
      if (!(v >= 0 && v <= 10)) return "expected 0 <= slot <= 10 s, got " + config_number(v);
      return expect(mac != MacKind::Tdma || v > 0, "expected a slot length > 0 s for mac tdma, got " + config_number(v));
    }));
    a->Visit(NCS_NVP(schedule)
                 .doc("tdma: slot owners, round_robin: the token's visits, fdma: band owners; in cycle order, LOOP.uplink or "
                      "LOOP.downlink (empty: each attached channel once)")
                 .at_most(4096));
    a->Visit(NCS_NVP(propagation).doc("csma: [s] two starts closer than this collide").check([this](const double& v) {
      if (!(v >= 0 && v <= 1)) return "expected 0 <= propagation <= 1 s, got " + config_number(v);
      // Collision detection needs the shortest frame to outlast the propagation (CSMA/CD's minimum frame).
      return expect(mac != MacKind::Csma || v * bit_rate < static_cast<double>(overhead_bits + 1),
                    "expected propagation < the shortest frame (overhead_bits + 1) / bit_rate = " +
                        config_number(static_cast<double>(overhead_bits + 1) / bit_rate) + " s, got " + config_number(v));
    }));
    a->Visit(NCS_NVP(backoff_slot).doc("csma: backoff unit [s] (0: the shortest frame)").check([](const double& v) {
      return expect(v >= 0 && v <= 10, "expected 0 <= backoff_slot <= 10 s, got " + config_number(v));
    }));
    a->Visit(NCS_NVP(max_attempts).doc("csma: a frame is dropped after this many collisions").check([](const long& v) {
      return expect(v >= 1 && v <= 1000, "expected 1..1000, got " + std::to_string(v));
    }));
    a->Visit(NCS_NVP(seed).doc("csma: seed of the backoff stream"));
    a->Visit(NCS_NVP(switch_latency).doc("switched: [s] from a frame's last bit into the switch to its output queue").check([](const double& v) {
      return expect(v >= 0 && v <= 1, "expected 0 <= switch_latency <= 1 s, got " + config_number(v));
    }));
    a->Visit(NCS_NVP(shared_buffer).doc("switched: queue bounds the frames of all output ports together (false: each port)"));
  }
};

}  // namespace ncs
