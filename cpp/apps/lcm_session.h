#pragma once

// What both processes do around their loops: check the LCM URL against the
// transport policy, open LCM, turn SIGINT/SIGTERM into a stop flag, and run
// LCM's receive loop until then.

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <lcm/lcm-cpp.hpp>
#include <memory>
#include <string>
#include <thread>

#include "lcm_url.h"

namespace retherm::apps {

/// Set by SIGINT or SIGTERM once InstallStopSignals() ran.
inline std::atomic<bool> g_stop{false};

inline void InstallStopSignals() {
  auto on_signal = [](int) { g_stop.store(true); };
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
}

/// LCM at `url`, or nullptr with the message printed and `*exit_code` set:
/// 2 for a URL the policy refuses, 1 when LCM cannot be opened.
inline std::unique_ptr<lcm::LCM> OpenLcm(const std::string& url, const char* program, int* exit_code) {
  if (const std::string why = CheckLcmUrl(url); !why.empty()) {
    std::fprintf(stderr, "%s: %s\n", program, why.c_str());
    *exit_code = 2;
    return nullptr;
  }
  auto lcm = std::make_unique<lcm::LCM>(url);
  if (!lcm->good()) {
    std::fprintf(stderr, "%s: cannot open LCM at %s\n", program, url.c_str());
    *exit_code = 1;
    return nullptr;
  }
  return lcm;
}

/// A receive thread's loop: dispatches `lcm`'s messages to their handlers
/// until `stop` is set. Nothing a sender can do may end the process: the
/// handlers do not throw, and anything LCM itself throws is counted in
/// `*failures` and the loop goes on.
inline void HandleUntilStopped(lcm::LCM& lcm, const std::atomic<bool>& stop, std::atomic<std::int64_t>* failures) {
  while (!stop.load()) {
    int rc = -1;
    try {
      rc = lcm.handleTimeout(50);
    } catch (...) {
      failures->fetch_add(1, std::memory_order_relaxed);
    }
    if (rc < 0) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
}

}  // namespace retherm::apps
