#pragma once

// The transport policy of the retherm processes: LCM over UDP multicast on
// an administratively scoped 239.255.x.y group with ttl=0, so that no packet
// ever leaves this host. Anything else is refused before LCM is created.
// memq:// (LCM's queue inside one process) is allowed only where the caller
// says so: unit tests that never leave their process.
//
// The same rule, with the same messages, is retherm.transport.check_lcm_url
// in Python; tests/data/lcm_urls.txt lists the URLs both are tested against.

#include <cstddef>
#include <string>
#include <vector>

namespace retherm::apps {

inline constexpr const char* kDefaultLcmUrl = "udpm://239.255.76.67:7667?ttl=0";

namespace internal {

/// Reads 1 to `max_digits` ASCII digits of `s` from `*pos` into `*out`,
/// followed by the character `end`, and moves `*pos` past it; false (and
/// nothing moved) otherwise.
inline bool ReadNumber(const std::string& s, std::size_t* pos, std::size_t max_digits, char end, std::string* out) {
  std::size_t i = *pos;
  while (i < s.size() && i - *pos < max_digits && s[i] >= '0' && s[i] <= '9') ++i;
  if (i == *pos || i >= s.size() || s[i] != end) return false;
  *out = s.substr(*pos, i - *pos);
  *pos = i + 1;
  return true;
}

}  // namespace internal

/// Empty if `url` is allowed, else why not.
///
/// Beyond the form udpm://239.255.X.Y:PORT?OPTIONS, the rule follows how LCM
/// reads a URL (lcm_parse_url, lcm_udpm.c): it reads the group with
/// inet_aton and the port with strtol(..., 0), where a leading 0 means octal
/// (so 076 would be 62), hence numbers are plain decimal; it splits the
/// options on '&' and ',' and keeps the last of repeated keys (so
/// "ttl=0&ttl=1" would send with ttl 1), hence no key may repeat and every
/// ttl must be exactly "0". Only printable ASCII without spaces is accepted
/// at all (what follows a NUL byte LCM would never see).
inline std::string CheckLcmUrl(const std::string& url, bool allow_memq = false) {
  if (allow_memq && url == "memq://") return {};
  const std::string quoted = "LCM URL '" + url + "'";
  for (const char ch : url) {
    if (ch < '!' || ch > '~') {
      return quoted + " is not allowed: it contains a space, a control character or a non-ASCII character";
    }
  }
  // udpm://239.255.X.Y:PORT?OPTIONS: X and Y 1 to 3 digits, PORT 1 to 5.
  static const std::string kPrefix = "udpm://239.255.";
  std::string x, y, port;
  std::size_t pos = kPrefix.size();
  if (url.compare(0, kPrefix.size(), kPrefix) != 0 || !internal::ReadNumber(url, &pos, 3, '.', &x) ||
      !internal::ReadNumber(url, &pos, 3, ':', &y) || !internal::ReadNumber(url, &pos, 5, '?', &port)) {
    return quoted + " is not allowed: must be udpm://239.255.X.Y:PORT?ttl=0 (multicast that stays on this host)";
  }
  for (const std::string* n : {&x, &y, &port}) {
    if (n->size() > 1 && (*n)[0] == '0') {
      return quoted + " has an invalid group address or port: numbers must be decimal without leading zeros";
    }
  }
  if (std::stoi(x) > 255 || std::stoi(y) > 255 || std::stoi(port) > 65535 || std::stoi(port) == 0) {
    return quoted + " has an invalid group address or port";
  }
  // The options, split as LCM splits them: a ttl must be given, every ttl
  // must be exactly 0, and no key may repeat.
  bool ttl_seen = false;
  const std::string opts = url.substr(pos);
  std::vector<std::string> keys;
  std::size_t start = 0;
  while (start <= opts.size()) {
    const std::size_t end = opts.find_first_of("&,", start);
    const std::string kv = opts.substr(start, end == std::string::npos ? std::string::npos : end - start);
    if (!kv.empty()) {
      const std::size_t eq = kv.find('=');
      const std::string key = kv.substr(0, eq);
      const std::string value = eq == std::string::npos ? "" : kv.substr(eq + 1);
      for (const std::string& k : keys) {
        if (k == key) return quoted + " repeats the option '" + key + "' (LCM would keep the last)";
      }
      keys.push_back(key);
      if (key == "ttl") {
        if (value != "0") return quoted + " must set ttl=0 so that no packet leaves this host";
        ttl_seen = true;
      }
    }
    if (end == std::string::npos) break;
    start = end + 1;
  }
  if (!ttl_seen) return quoted + " must set ttl=0 so that no packet leaves this host";
  return {};
}

}  // namespace retherm::apps
