#pragma once

// A lock-free wake-up from one thread to another: the receive thread rings
// after it has pushed a sample into its SPSC queue; the control thread
// sleeps in the kernel (futex) until the bell rings or an absolute
// CLOCK_MONOTONIC deadline passes. No mutex, no busy wait: a sleeping
// control thread leaves the core to the receive path.

#include <linux/futex.h>
#include <sys/syscall.h>
#include <time.h>
#include <unistd.h>

#include <atomic>
#include <cstdint>

namespace retherm::apps {

class Doorbell {
 public:
  /// The current ring count; pass it to WaitUntil() after checking for work.
  std::uint32_t Peek() const noexcept { return word_.load(std::memory_order_acquire); }

  /// Wake the waiting thread (if any). Async-signal-safe, never blocks.
  void Ring() noexcept {
    word_.fetch_add(1, std::memory_order_release);
    syscall(SYS_futex, reinterpret_cast<std::uint32_t*>(&word_), FUTEX_WAKE_PRIVATE, 1, nullptr, nullptr, 0);
  }

  /// Sleep until the bell has rung since `seen` was peeked, or until
  /// `deadline_ns` on CLOCK_MONOTONIC, or a signal. Returns at once if it
  /// already rang. The caller re-checks its work either way.
  void WaitUntil(std::uint32_t seen, std::int64_t deadline_ns) noexcept {
    timespec ts;
    ts.tv_sec = deadline_ns / 1000000000;
    ts.tv_nsec = deadline_ns % 1000000000;
    // FUTEX_WAIT_BITSET takes an absolute CLOCK_MONOTONIC timeout.
    syscall(SYS_futex, reinterpret_cast<std::uint32_t*>(&word_), FUTEX_WAIT_BITSET_PRIVATE, seen, &ts, nullptr,
            FUTEX_BITSET_MATCH_ANY);
  }

 private:
  static_assert(sizeof(std::atomic<std::uint32_t>) == sizeof(std::uint32_t), "futex word must be 32 bits");
  std::atomic<std::uint32_t> word_{0};
};

}  // namespace retherm::apps
