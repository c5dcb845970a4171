// The configuration of a shared network medium (scenario `networks:`, docs/NETWORKS.md): its bit rate,
// per-frame overhead, queue and MAC, with one field list (common/config_archive.hpp).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Dense>

#include "common/config_archive.hpp"

namespace ncs {

// fifo: switched, first come first served; priority: CAN-style arbitration (lower value wins);
// tdma: a cycle of slots, each owned by one channel; csma: carrier sense, collisions, random backoff;
// round_robin: a token visits the channels in cycle order, its holder sends one frame; fdma: each
// channel sends on bands of its own, a share of the bit rate, without waiting for the others;
// switched: full-duplex links from each port into a store-and-forward switch, output queues per port;
// wireless: unslotted CSMA/CA with ACK and retries over a radio channel (positions, path loss, SINR).
enum class MacKind { Fifo, Priority, Tdma, Csma, RoundRobin, Fdma, Switched, Wireless };

MacKind parse_mac_kind(const std::string& s);  // throws std::invalid_argument listing the names
std::string to_string(MacKind m);

// wireless: the standard whose constants are the defaults of the timing and radio fields.
enum class WirelessProfile { Ieee802154, Ieee80211b };
WirelessProfile parse_wireless_profile(const std::string& s);  // "802.15.4", "802.11b"
std::string to_string(WirelessProfile p);
// wireless: the bit error rate's model: oqpsk (IEEE 802.15.4 2.4 GHz O-QPSK with its 16-ary
// spreading, the standard's Annex E form) or dbpsk (0.5 exp(-SINR), an 802.11b-like DBPSK).
enum class BerModel { Oqpsk, Dbpsk };
BerModel parse_ber_model(const std::string& s);
std::string to_string(BerModel m);
// "" when text is empty or a valid path loss expression of the distance d, else what is wrong
// (channel/wireless.cpp, where it is compiled).
std::string path_loss_expr_error(const std::string& text);

// The defaults a wireless profile gives (docs/NETWORKS.md cites the clauses).
struct WirelessDefaults {
  double bit_rate, preamble, unit_backoff, cca_time, turnaround, ack_delay, ack_wait;
  long overhead_bits, ack_bits, min_be, max_be, max_backoffs, max_retries;
  double tx_power, noise_floor, sensitivity;
  BerModel ber;
};
inline WirelessDefaults wireless_defaults(WirelessProfile p) {
  if (p == WirelessProfile::Ieee80211b)
    return {11e6, 192e-6, 20e-6, 50e-6, 5e-6,  10e-6, 222e-6,         224, 112, 5,
            10,   16,     7,     15.0,  -91.0, -76.0, BerModel::Dbpsk};
  return {250e3, 192e-6, 320e-6, 128e-6, 192e-6, 192e-6, 864e-6,         88, 40, 3,
          5,     4,      3,      0.0,    -100.0, -85.0,  BerModel::Oqpsk};
}

struct MediumConfig {
  MacKind mac{MacKind::Fifo};
  WirelessProfile profile{WirelessProfile::Ieee802154};
  double bit_rate{125000.0};  // [bit/s]
  long overhead_bits{47};     // header bits per frame (47: CAN 2.0A data frame without stuffing)
  long queue{16};             // frames waiting for the medium (all channels); a full queue drops the frame
  // tdma
  double slot{0.0};  // slot length [s] (> 0 for tdma)
  // tdma: slot owners in cycle order; round_robin: the token's visits in cycle order; fdma: band
  // owners (bit_rate / size each). "LOOP.uplink" / "LOOP.downlink"; empty: every attached channel once.
  std::vector<std::string> schedule;
  // csma
  double propagation{1e-6};  // [s] a start within this time of another's start collides
  double backoff_slot{0.0};  // [s] backoff unit (0: the shortest frame, (overhead_bits + 1) / bit_rate)
  long max_attempts{16};     // a frame that collided this many times is dropped
  std::uint64_t seed{1};     // the backoff stream
  // switched
  double switch_latency{5e-6};  // [s] from a frame's last bit in to its output queue
  bool shared_buffer{false};    // `queue` bounds all output ports together (else each port)
  // wireless (defaults: the profile's, wireless_defaults; docs/NETWORKS.md)
  double preamble{0.0};         // [s] PHY preamble and header of every frame and ACK (0 unless wireless)
  double unit_backoff{320e-6};  // [s] aUnitBackoffPeriod
  double cca_time{128e-6};      // [s] clear channel assessment
  double turnaround{192e-6};    // [s] receive to transmit after a clear CCA
  long min_be{3}, max_be{5};    // macMinBE, macMaxBE
  long max_backoffs{4};         // macMaxCSMABackoffs: a busy CCA more than this drops (channel_access)
  long max_retries{3};        // macMaxFrameRetries: a frame unacknowledged after this many retries is dropped (retries)
  long ack_bits{40};          // the ACK's bits after the preamble
  double ack_delay{192e-6};   // [s] from a received frame's end to its ACK's start
  double ack_wait{864e-6};    // [s] macAckWaitDuration: from the frame's end to its retry without an ACK
  double tx_power{0.0};       // [dBm]
  double path_loss_d0{1.0};   // [m] reference distance
  double path_loss_p0{40.0};  // [dB] loss at d0 (40: free space at 2.4 GHz and 1 m)
  double path_loss_exponent{3.0};  // a: P_rx = tx_power - p0 - 10 a log10(d / d0) (d < d0 counts as d0)
  std::string
      path_loss_expr;  // [dB] the path loss as an expression of d [m]: P_rx = tx_power - L(d); "": the model above
  double noise_floor{-100.0};   // [dBm]
  double sensitivity{-85.0};    // [dBm] below it no frame is received (PER = 1)
  double cca_threshold{-75.0};  // [dBm] CCA: busy when the power on the air reaches it (default sensitivity + 10)
  BerModel ber{BerModel::Oqpsk};

  WirelessDefaults profile_defaults() const { return wireless_defaults(profile); }
  bool wireless() const { return mac == MacKind::Wireless; }

  template <typename Archive>
  void Serialize(Archive* a) {
    SerializeMac(a);
    SerializeWireless(a);
    SerializePropagation(a);
  }

 private:
  // The MAC's fields (every medium), then the wireless radio's timing and its propagation (mac:
  // wireless), in this order.
  template <typename Archive>
  void SerializeMac(Archive* a) {
    a->Visit(NCS_NVP(mac)
                 .doc("fifo, priority, tdma, csma, round_robin, fdma, switched or wireless")
                 .text_as(parse_mac_kind, [](const MacKind& m) { return to_string(m); }));
    a->Visit(
        NCS_NVP(profile)
            .doc("wireless: 802.15.4 or 802.11b, the standard whose constants are the defaults of the wireless fields")
            .text_as(parse_wireless_profile, [](const WirelessProfile& p) { return to_string(p); }));
    a->Visit(NCS_NVP(bit_rate)
                 .doc("[bit/s] of the medium (wireless: the profile's, 250000 or 11e6)")
                 .fallback([this] { return wireless() ? profile_defaults().bit_rate : bit_rate; })
                 .check([](const double& v) {
                   return expect(v >= 1 && v <= 1e12, "expected 1 <= bit_rate <= 1e12 bit/s, got " + config_number(v));
                 }));
    a->Visit(NCS_NVP(overhead_bits)
                 .doc("header bits per frame (47: CAN 2.0A, ~500: UDP over Ethernet; wireless: the MAC header and FCS, "
                      "88 or 224)")
                 .fallback([this] { return wireless() ? profile_defaults().overhead_bits : overhead_bits; })
                 .check([](const long& v) {
                   return expect(v >= 0 && v <= 100000, "expected 0..100000 bits, got " + std::to_string(v));
                 }));
    a->Visit(NCS_NVP(queue)
                 .doc("frames that may wait for the medium (all channels); a full queue drops")
                 .check([](const long& v) {
                   return expect(v >= 1 && v <= 1000000, "expected 1..1000000 frames, got " + std::to_string(v));
                 }));
    a->Visit(NCS_NVP(slot).doc("tdma: slot length [s]").check([this](const double& v) {
      if (!(v >= 0 && v <= 10)) return "expected 0 <= slot <= 10 s, got " + config_number(v);
      return expect(mac != MacKind::Tdma || v > 0,
                    "expected a slot length > 0 s for mac tdma, got " + config_number(v));
    }));
    a->Visit(
        NCS_NVP(schedule)
            .doc(
                "tdma: slot owners, round_robin: the token's visits, fdma: band owners; in cycle order, LOOP.uplink or "
                "LOOP.downlink (empty: each attached channel once)")
            .at_most(4096));
    a->Visit(NCS_NVP(propagation).doc("csma: [s] two starts closer than this collide").check([this](const double& v) {
      if (!(v >= 0 && v <= 1)) return "expected 0 <= propagation <= 1 s, got " + config_number(v);
      // Collision detection needs the shortest frame to outlast the propagation (CSMA/CD's minimum frame).
      return expect(mac != MacKind::Csma || v * bit_rate < static_cast<double>(overhead_bits + 1),
                    "expected propagation < the shortest frame (overhead_bits + 1) / bit_rate = " +
                        config_number(static_cast<double>(overhead_bits + 1) / bit_rate) + " s, got " +
                        config_number(v));
    }));
    a->Visit(NCS_NVP(backoff_slot).doc("csma: backoff unit [s] (0: the shortest frame)").check([](const double& v) {
      return expect(v >= 0 && v <= 10, "expected 0 <= backoff_slot <= 10 s, got " + config_number(v));
    }));
    a->Visit(NCS_NVP(max_attempts).doc("csma: a frame is dropped after this many collisions").check([](const long& v) {
      return expect(v >= 1 && v <= 1000, "expected 1..1000, got " + std::to_string(v));
    }));
    a->Visit(NCS_NVP(seed).doc("csma, wireless: seed of the random stream (backoffs, frame errors)"));
    a->Visit(NCS_NVP(switch_latency)
                 .doc("switched: [s] from a frame's last bit into the switch to its output queue")
                 .check([](const double& v) {
                   return expect(v >= 0 && v <= 1, "expected 0 <= switch_latency <= 1 s, got " + config_number(v));
                 }));
    a->Visit(NCS_NVP(shared_buffer)
                 .doc("switched: queue bounds the frames of all output ports together (false: each port)"));
  }
  template <typename Archive>
  void SerializeWireless(Archive* a) {
    const auto time_field = [a, this](Field<double> f, double WirelessDefaults::*def) {
      a->Visit(std::move(f)
                   .fallback([this, def, v = f.value] { return wireless() ? profile_defaults().*def : *v; })
                   .check([](const double& v) {
                     return expect(v >= 0 && v <= 1, "expected 0 <= value <= 1 s, got " + config_number(v));
                   }));
    };
    const auto count_field = [a, this](Field<long> f, long WirelessDefaults::*def, long lo, long hi) {
      a->Visit(std::move(f)
                   .fallback([this, def, v = f.value] { return wireless() ? profile_defaults().*def : *v; })
                   .check([lo, hi](const long& v) {
                     return expect(v >= lo && v <= hi, "expected " + std::to_string(lo) + ".." + std::to_string(hi) +
                                                           ", got " + std::to_string(v));
                   }));
    };
    time_field(
        NCS_NVP(preamble).doc(
            "wireless: [s] PHY preamble and header of every frame and ACK (802.15.4: SHR + PHR, 802.11b: long PLCP)"),
        &WirelessDefaults::preamble);
    time_field(
        NCS_NVP(unit_backoff).doc("wireless: [s] the backoff unit (802.15.4 aUnitBackoffPeriod, 802.11b aSlotTime)"),
        &WirelessDefaults::unit_backoff);
    time_field(NCS_NVP(cca_time).doc("wireless: [s] clear channel assessment (802.11b: DIFS)"),
               &WirelessDefaults::cca_time);
    time_field(NCS_NVP(turnaround).doc("wireless: [s] from a clear CCA to the first bit on the air"),
               &WirelessDefaults::turnaround);
    count_field(NCS_NVP(min_be).doc("wireless: macMinBE, the first backoff is 0..2^min_be - 1 units"),
                &WirelessDefaults::min_be, 0, 20);
    count_field(NCS_NVP(max_be).doc("wireless: macMaxBE, the backoff exponent's limit"), &WirelessDefaults::max_be, 0,
                20);
    count_field(
        NCS_NVP(max_backoffs).doc("wireless: macMaxCSMABackoffs, busy CCAs tolerated before a channel_access drop"),
        &WirelessDefaults::max_backoffs, 0, 1000);
    count_field(NCS_NVP(max_retries).doc("wireless: macMaxFrameRetries, retransmissions before a retries drop"),
                &WirelessDefaults::max_retries, 0, 1000);
    count_field(NCS_NVP(ack_bits).doc("wireless: bits of the ACK after its preamble (802.15.4: 5 bytes, 802.11b: 14)"),
                &WirelessDefaults::ack_bits, 1, 100000);
    time_field(NCS_NVP(ack_delay).doc("wireless: [s] from a received frame's last bit to its ACK's first (802.15.4 "
                                      "aTurnaroundTime, 802.11b SIFS)"),
               &WirelessDefaults::ack_delay);
    time_field(NCS_NVP(ack_wait).doc(
                   "wireless: [s] from a frame's last bit to its retry when no ACK came (macAckWaitDuration)"),
               &WirelessDefaults::ack_wait);
  }
  // The radio's power, path loss, noise and bit errors (mac: wireless).
  template <typename Archive>
  void SerializePropagation(Archive* a) {
    const auto dbm_field = [a, this](Field<double> f, double WirelessDefaults::*def) {
      a->Visit(std::move(f)
                   .fallback([this, def, v = f.value] { return wireless() ? profile_defaults().*def : *v; })
                   .check([](const double& v) {
                     return expect(v >= -300 && v <= 100, "expected -300..100 dBm, got " + config_number(v));
                   }));
    };
    dbm_field(NCS_NVP(tx_power).doc("wireless: [dBm] transmit power of every radio"), &WirelessDefaults::tx_power);
    a->Visit(
        NCS_NVP(path_loss_d0).doc("wireless: [m] reference distance d0 of the path loss").check([](const double& v) {
          return expect(v > 0 && v <= 1e6, "expected 0 < path_loss_d0 <= 1e6 m, got " + config_number(v));
        }));
    a->Visit(NCS_NVP(path_loss_p0)
                 .doc("wireless: [dB] path loss at d0 (40: free space at 2.4 GHz, 1 m)")
                 .check([](const double& v) {
                   return expect(v >= 0 && v <= 300, "expected 0..300 dB, got " + config_number(v));
                 }));
    a->Visit(NCS_NVP(path_loss_exponent)
                 .doc("wireless: a of P_rx = tx_power - p0 - 10 a log10(d / d0) (2: free space, 3-4: indoors)")
                 .check([](const double& v) {
                   return expect(v >= 0 && v <= 10, "expected 0..10, got " + config_number(v));
                 }));
    a->Visit(NCS_NVP(path_loss_expr)
                 .doc("wireless: [dB] the path loss as an expression of the distance d [m] (e.g. \"40 + 30 * "
                      "log10(max(d, 1))\"), "
                      "P_rx = tx_power - L(d), instead of path_loss_d0, path_loss_p0 and path_loss_exponent; \"\": "
                      "that model")
                 .check([](const std::string& v) {
                   const std::string e = path_loss_expr_error(v);
                   return expect(e.empty(), e);
                 }));
    dbm_field(NCS_NVP(noise_floor).doc("wireless: [dBm] noise power in the receiver's band"),
              &WirelessDefaults::noise_floor);
    dbm_field(NCS_NVP(sensitivity).doc("wireless: [dBm] a frame received weaker than this is lost (PER = 1)"),
              &WirelessDefaults::sensitivity);
    a->Visit(NCS_NVP(cca_threshold)
                 .doc("wireless: [dBm] CCA reports busy from this power on the air (default sensitivity + 10)")
                 .fallback([this] { return wireless() ? sensitivity + 10.0 : cca_threshold; })
                 .check([](const double& v) {
                   return expect(v >= -300 && v <= 100, "expected -300..100 dBm, got " + config_number(v));
                 }));
    a->Visit(NCS_NVP(ber)
                 .doc("wireless: bit errors from SINR, oqpsk (802.15.4 Annex E) or dbpsk (0.5 exp(-SINR))")
                 .fallback([this] { return wireless() ? profile_defaults().ber : ber; })
                 .text_as(parse_ber_model, [](const BerModel& m) { return to_string(m); }));
  }
};

// The channels attached to a medium, in index order: loop order, uplink before downlink, named
// "LOOP.uplink" / "LOOP.downlink" (the names of a tdma schedule).
struct MediumChannel {
  std::string name;
  std::size_t loop{0};
  bool uplink{true};
  long priority{0};
  std::string port_from, port_to;  // switched medium: resolved (LOOP.plant / LOOP.controller by default)
  // wireless medium: the sender's and the receiver's position, expressions of the loop's plant
  // state (resolved: "0" by default, a downlink's from its uplink's), the plant's order and x0
  // (what the positions are evaluated on before the loop's first uplink sample).
  std::string from_x{"0"}, from_y{"0"}, to_x{"0"}, to_y{"0"};
  int order{1};
  Eigen::VectorXd x0;
};

}  // namespace ncs
