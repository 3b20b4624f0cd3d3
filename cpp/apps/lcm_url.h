#pragma once

// The transport policy of the retherm processes: LCM over UDP multicast on
// an administratively scoped 239.255.x.y group with ttl=0, so that no packet
// ever leaves this host. Anything else is refused before LCM is created.

#include <cstdio>
#include <regex>
#include <string>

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
  // The options: ttl=0 is required; other options are passed through.
  const std::string opts = "&" + m[4].str() + "&";
  if (opts.find("&ttl=0&") == std::string::npos) {
    return "LCM URL '" + url + "' must set ttl=0 so that no packet leaves this host";
  }
  return {};
}

}  // namespace retherm::apps
