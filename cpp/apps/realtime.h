#pragma once

// Real-time set-up of a periodic thread: SCHED_FIFO and locked memory where
// the system allows it, absolute deadlines on CLOCK_MONOTONIC, and a
// fixed-size latency histogram (no allocation in the loop).

#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>
#include <time.h>

#include <array>
#include <cerrno>
#include <cstdint>
#include <cstring>
#include <string>

namespace retherm::apps {

inline std::int64_t MonotonicUs() {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1000000 + ts.tv_nsec / 1000;
}

inline std::int64_t MonotonicNs() {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1000000000 + ts.tv_nsec;
}

inline void SleepUntilNs(std::int64_t deadline_ns) {
  timespec ts;
  ts.tv_sec = deadline_ns / 1000000000;
  ts.tv_nsec = deadline_ns % 1000000000;
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
}

/// What the real-time set-up achieved, and a readable account of it.
struct RealtimeStatus {
  bool fifo = false;
  bool memory_locked = false;
  std::string message;
};

/// Try SCHED_FIFO at `priority` for the calling thread, and lock memory.
inline RealtimeStatus MakeRealtime(int priority, bool lock_memory) {
  RealtimeStatus s;
  sched_param sp{};
  sp.sched_priority = priority;
  const int rc = pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp);
  s.fifo = rc == 0;
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  // A sanitizer maps terabytes of shadow memory: locking it would fault it all in.
  const bool sanitized = true;
#else
  const bool sanitized = false;
#endif
  if (lock_memory && !sanitized) s.memory_locked = mlockall(MCL_CURRENT | MCL_FUTURE) == 0;
  const int mlock_errno = sanitized ? ENOTSUP : errno;
  s.message = s.fifo ? "SCHED_FIFO priority " + std::to_string(priority)
                     : std::string("NOT real-time: SCHED_FIFO refused (") + std::strerror(rc) +
                           "); running under SCHED_OTHER, expect ~50 us more wake-up latency";
  if (lock_memory) {
    s.message +=
        s.memory_locked ? ", memory locked" : std::string(", memory NOT locked (") + std::strerror(mlock_errno) + ")";
  }
  return s;
}

/// Back to SCHED_OTHER for the calling thread (for threads that inherited a
/// real-time policy but do not need it).
inline void MakeTimeShared() {
  sched_param sp{};
  sp.sched_priority = 0;
  (void)pthread_setschedparam(pthread_self(), SCHED_OTHER, &sp);
}

/// Latency histogram in 1 us bins up to Bins us (the last bin collects the
/// rest), with the exact maximum and mean. Add() is O(1) and allocation-free.
template <int Bins>
class BasicLatencyStats {
 public:
  static constexpr int kBins = Bins;
  void Add(std::int64_t latency_ns) noexcept {
    std::int64_t us = latency_ns / 1000;
    if (us < 0) us = 0;
    if (us >= kBins) us = kBins - 1;
    ++bins_[static_cast<size_t>(us)];
    ++count_;
    sum_ns_ += latency_ns;
    if (latency_ns > max_ns_) max_ns_ = latency_ns;
  }
  void Reset() noexcept {
    bins_.fill(0);
    count_ = 0;
    max_ns_ = 0;
    sum_ns_ = 0;
  }
  std::int64_t count() const { return count_; }
  double max_us() const { return max_ns_ * 1e-3; }
  /// Mean in us (0 when empty), from the exact values, not the bins.
  double mean_us() const {
    return count_ > 0 ? static_cast<double>(sum_ns_) * 1e-3 / static_cast<double>(count_) : 0.0;
  }
  /// The q-quantile (0..1) in us, to 1 us resolution.
  double QuantileUs(double q) const noexcept {  // q clamped to [0, 1]
    if (count_ == 0) return 0.0;
    if (!(q >= 0.0)) q = 0.0;  // also NaN
    if (q > 1.0) q = 1.0;
    const std::int64_t target = static_cast<std::int64_t>(q * static_cast<double>(count_ - 1));
    std::int64_t seen = 0;
    for (int i = 0; i < kBins; ++i) {
      seen += bins_[static_cast<size_t>(i)];
      if (seen > target) return static_cast<double>(i);
    }
    return kBins;
  }

 private:
  std::array<std::int64_t, kBins> bins_{};
  std::int64_t count_ = 0;
  std::int64_t max_ns_ = 0;
  std::int64_t sum_ns_ = 0;
};

/// Wake-up and transport latencies of a whole run: up to 20 ms.
using LatencyStats = BasicLatencyStats<20000>;
/// Latencies of one shot: up to 5 ms (small enough to reset per shot).
using ShotLatencyStats = BasicLatencyStats<5000>;

}  // namespace retherm::apps
