// dds.security: DDS Security (authentication, access control, cryptography) of a run, its field
// list (common/config_archive.hpp). What the fields mean and the keystore layout: docs/SECURITY.md.
#pragma once

#include <optional>
#include <string>

#include "common/config_archive.hpp"

namespace ncs {

struct SecurityConfig {
  // Unset: resolved by load_scenario (false on the loopback transport, true for udp and
  // discovery-server and whenever a bridge drives a real device). Always set after loading.
  std::optional<bool> enabled;
  // The keystore made by `tools/ncs keys`. A relative path is resolved by load_scenario against
  // $NCS_KEYSTORE_BASE (the launcher sets it: the folder holding out/), else the working directory.
  std::string keystore{"keys"};
  // What the governance document asks of every topic of the domain:
  //   encrypt: authenticated and signed discovery and liveliness, payloads AES-GCM encrypted;
  //   sign:    the same with payloads only authenticated (GMAC), readable on the wire;
  //   none:    authentication and access control only, payloads in clear.
  std::string protection{"encrypt"};
  // Not a field: why an unset `enabled` resolved to true ("transport udp", ...), for the launcher's message.
  std::string default_reason;

  template <typename Archive>
  void Serialize(Archive* a) {
    a->Visit(NCS_NVP(enabled).doc(
        "DDS Security on (default: false on loopback, true for udp, discovery-server and a bridge on a real device)"));
    a->Visit(
        NCS_NVP(keystore).doc("keystore of `tools/ncs keys` (relative: beside out/)").check([](const std::string& v) {
          return expect(!v.empty(), "expected a folder (the keystore of `tools/ncs keys`), got an empty string");
        }));
    a->Visit(NCS_NVP(protection)
                 .doc("encrypt, sign or none: payload protection (discovery is always authenticated)")
                 .check([](const std::string& v) {
                   return expect(v == "encrypt" || v == "sign" || v == "none",
                                 "expected encrypt, sign or none, got '" + v + "'");
                 }));
  }
};

}  // namespace ncs
