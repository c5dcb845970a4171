// An enumeration's names in one table: to_string and parse read the same pairs.
#pragma once

#include <cstddef>
#include <optional>
#include <string>
#include <utility>

namespace ncs {

template <typename E, std::size_t N>
std::string enum_name(const std::pair<E, const char*> (&names)[N], E e, const char* unknown = "?") {
  for (const auto& [value, name] : names)
    if (value == e) return name;
  return unknown;
}

template <typename E, std::size_t N>
std::optional<E> enum_parse(const std::pair<E, const char*> (&names)[N], const std::string& s) {
  for (const auto& [value, name] : names)
    if (s == name) return value;
  return std::nullopt;
}

}  // namespace ncs
