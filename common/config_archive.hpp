// The field list of a config struct (after Drake's Serialize(Archive*) pattern). Each unit's config
// struct lists its fields once:
//
//   template <typename Archive>
//   void Serialize(Archive* a) {
//     a->Visit(NCS_NVP(noise_std).doc("additive Gaussian measurement noise").check([](double v) {
//       return expect(v >= 0, "expected noise_std >= 0, got " + config_number(v));
//     }));
//     a->Visit(NCS_NVP(seed).doc("random seed"));
//   }
//
// and that list drives everything the scenario layer does with the struct: the YAML reader of
// common/scenario.cpp decodes each field (the value the struct holds before decoding is the default;
// `fallback` gives a default that depends on fields read before it), rejects unknown keys, then runs the
// range checks in list order; the YAML writer (to_yaml) writes the fields in list order; the doc archive
// (config_fields) lists name, default and doc. No YAML here: unit headers stay free of yaml-cpp.
#pragma once

#include <cstddef>
#include <functional>
#include <limits>
#include <sstream>
#include <string>
#include <type_traits>
#include <vector>

namespace ncs {

// MAX_DIM of idl/ncs.idl: upper bound of plant.order and of every vector/matrix size in a scenario.
inline constexpr int kScenarioMaxDim = 32;
// Every float of a scenario is finite with |value| <= this, unless its field documents +-inf (actuator limits).
inline constexpr double kScenarioMaxMagnitude = 1e9;
// Upper bound of every timeout and lease of a scenario [s].
inline constexpr double kConfigMaxTimeout = 3600.0;

// A double as error messages print it (17 significant digits, shortest form).
inline std::string config_number(double d) {
  std::ostringstream os;
  os.precision(17);
  os << d;
  return os.str();
}

// For check functions: "" when ok, else the message (what was expected and what was given).
inline std::string expect(bool ok, const std::string& message) { return ok ? std::string() : message; }

// One field of a field list: its YAML key, where it lives, and what the archives need to know about it.
template <typename T>
struct Field {
  const char* name;
  T* value;
  const char* text{""};                               // one line of documentation
  std::function<T()> fallback_fn;                     // default when the key is absent (else the current value)
  std::function<std::string(const T&)> check_fn;      // range check: "" or the message (after unknown keys)
  std::function<std::string(const T&)> check_now_fn;  // range check run right after decoding (later defaults need it)
  std::function<T(const std::string&)> parse_fn;      // enums: from text; throws std::invalid_argument
  std::function<std::string(const T&)> print_fn;      // enums: to text
  bool allow_inf{false};                              // floats: -inf/+inf allowed (documented per field)
  std::size_t max_entries{0};                         // lists: at most this many entries (0: MAX_DIM)
  std::function<long()> square_dim;                   // matrices: the size a scalar stands for (times identity)

  Field&& doc(const char* t) && {
    text = t;
    return std::move(*this);
  }
  template <typename F>
  Field&& fallback(F f) && {
    fallback_fn = std::move(f);
    return std::move(*this);
  }
  template <typename F>
  Field&& check(F f) && {
    check_fn = std::move(f);
    return std::move(*this);
  }
  template <typename F>
  Field&& check_now(F f) && {
    check_now_fn = std::move(f);
    return std::move(*this);
  }
  template <typename P, typename Q>
  Field&& text_as(P parse, Q print) && {
    parse_fn = std::move(parse);
    print_fn = std::move(print);
    return std::move(*this);
  }
  Field&& unbounded() && {
    allow_inf = true;
    return std::move(*this);
  }
  Field&& at_most(std::size_t n) && {
    max_entries = n;
    return std::move(*this);
  }
  template <typename F>
  Field&& square(F dim) && {
    square_dim = std::move(dim);
    return std::move(*this);
  }
};

template <typename T>
Field<T> make_field(const char* name, T* value) {
  Field<T> f{};
  f.name = name;
  f.value = value;
  return f;
}

}  // namespace ncs

// A field of `this` named as in the struct: NCS_NVP(delta) is the key "delta" of member delta.
#define NCS_NVP(member) ::ncs::make_field(#member, &(member))
