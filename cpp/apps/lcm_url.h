#pragma once

// The transport policy of the retherm processes: LCM over UDP multicast on
// an administratively scoped 239.255.x.y group with ttl=0, so that no packet
// ever leaves this host. Anything else is refused before LCM is created.

#include <cstdio>
#include <regex>
#include <string>
#include <vector>

namespace retherm::apps {

inline constexpr const char* kDefaultLcmUrl = "udpm://239.255.76.67:7667?ttl=0";

/// Empty if `url` is allowed, else why not.
inline std::string CheckLcmUrl(const std::string& url) {
  static const std::regex kUdpm(R"(^udpm://239\.255\.(\d{1,3})\.(\d{1,3}):(\d{1,5})\?(.*)$)");
  std::smatch m;
  if (!std::regex_match(url, m, kUdpm)) {
    return "LCM URL '" + url + "' is not allowed: must be udpm://239.255.X.Y:PORT?ttl=0 (multicast that stays on this host)";
  }
  if (std::stoi(m[1]) > 255 || std::stoi(m[2]) > 255 || std::stoi(m[3]) > 65535 || std::stoi(m[3]) == 0) {
    return "LCM URL '" + url + "' has an invalid group address or port";
  }
  // The options, split as LCM splits them (on '&' and ','): a ttl must be
  // given, and every ttl must be exactly 0 (LCM keeps the last of repeated
  // keys, so "ttl=0&ttl=1" would send with ttl 1); no key may repeat.
  bool ttl_seen = false;
  std::string opts = m[4].str();
  std::vector<std::string> keys;
  size_t start = 0;
  while (start <= opts.size()) {
    const size_t end = opts.find_first_of("&,", start);
    const std::string kv = opts.substr(start, end == std::string::npos ? std::string::npos : end - start);
    if (!kv.empty()) {
      const size_t eq = kv.find('=');
      const std::string key = kv.substr(0, eq);
      const std::string value = eq == std::string::npos ? "" : kv.substr(eq + 1);
      for (const std::string& k : keys) {
        if (k == key) return "LCM URL '" + url + "' repeats the option '" + key + "'";
      }
      keys.push_back(key);
      if (key == "ttl") {
        if (value != "0") return "LCM URL '" + url + "' must set ttl=0 so that no packet leaves this host";
        ttl_seen = true;
      }
    }
    if (end == std::string::npos) break;
    start = end + 1;
  }
  if (!ttl_seen) return "LCM URL '" + url + "' must set ttl=0 so that no packet leaves this host";
  return {};
}

}  // namespace retherm::apps
