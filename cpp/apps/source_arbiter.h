#pragma once

// The plant's laser bridge serves one engine at a time. Like a bridge wired
// to one controller, it follows one command source (the engines' random
// source_id): while commands of a second source arrive within the watchdog
// time of the first's, the laser is held off (both are "active"); a source
// may take over once the other has been silent for the watchdog time (an
// engine restarted, with a new source id), unless it appeared while the
// owner was active: such a source is barred for good (a rogue publishing
// through the engine's stall must not drive the laser).
// Pure logic on the commands' receipt times; no clock.

#include <array>
#include <cstdint>

namespace retherm::apps {

class SourceArbiter {
 public:
  /// Sources count as active for `watchdog_us` after their last command.
  explicit SourceArbiter(std::int64_t watchdog_us) noexcept : watchdog_us_(watchdog_us) {}

  /// Whether a command of `source_id` received at `t_us` may drive the laser
  /// (false: the laser is held off). Calls come in receipt order.
  bool Accept(std::int64_t source_id, std::int64_t t_us) noexcept;

  /// How many times a second source appeared beside the owner: a source other
  /// than the last second one (the same one coming back later is not counted
  /// again, though the laser is held off again).
  std::int64_t conflicts() const noexcept { return conflicts_; }
  /// Whether a source has been followed yet, and which.
  bool has_owner() const noexcept { return has_owner_; }
  std::int64_t owner() const noexcept { return owner_; }

 private:
  // Every source_id is a source, 0 included (the engines' ids are odd, a
  // foreign sender's may be anything): "none" is a flag, not an id.
  std::int64_t watchdog_us_;
  bool has_owner_ = false, has_other_ = false;
  std::int64_t owner_ = 0, owner_last_us_ = 0;
  std::int64_t other_ = 0, other_last_us_ = 0;
  std::int64_t conflicts_ = 0;
  // The sources that appeared beside an active owner (the newest kBarred of them).
  static constexpr std::int64_t kBarred = 16;
  std::array<std::int64_t, kBarred> barred_{};
  std::int64_t barred_count_ = 0;
  bool Barred(std::int64_t source_id) const noexcept;
};

}  // namespace retherm::apps
