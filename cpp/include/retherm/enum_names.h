#pragma once

// The names of enum values as config files and messages spell them: one
// table per enum (next to the enum), read both ways, by ToString() and by
// the TOML loader, and exposed to Python by the bindings, so that no other
// place spells them.

#include <cstddef>
#include <string_view>

namespace retherm {

template <typename Enum>
struct EnumName {
  Enum value;
  const char* name;
};

/// The name of `value` in `table`, or "unknown" for a value it lacks.
template <typename Enum, std::size_t N>
constexpr const char* NameOf(const EnumName<Enum> (&table)[N], Enum value) noexcept {
  for (const EnumName<Enum>& e : table) {
    if (e.value == value) return e.name;
  }
  return "unknown";
}

/// Sets `*value` to the value named `name` in `table`; false if none is.
template <typename Enum, std::size_t N>
constexpr bool ValueOf(const EnumName<Enum> (&table)[N], std::string_view name, Enum* value) noexcept {
  for (const EnumName<Enum>& e : table) {
    if (name == e.name) {
      *value = e.value;
      return true;
    }
  }
  return false;
}

}  // namespace retherm
