#pragma once

// The control tick locked to the OA probe.
//
// The probe fires `window` pulses per control period on its own clock; the
// pulses of one period form a group, identified by the probe's pulse
// counter: group(seq) = floor(seq / window), so pulse seq is the last of its
// group when seq % window == window - 1. A control step is due
//
//   - when the last pulse of the next group has arrived (kSample): the step
//     then runs on the freshest possible samples, as the lock-step
//     convention of the design model assumes;
//   - when a pulse of a later group has arrived although the next group never
//     completed (kGroupEnded: its last pulse was lost);
//   - at the backstop deadline (kClock) when neither happened: the expected
//     arrival of the group's last pulse plus a slack. The step then runs on
//     whatever arrived, and the supervisor's timeouts decide the rest.
//
// The expected arrival is phase-locked to the observed arrivals: each pulse
// of a group still to come predicts when the group's last pulse is due (its
// arrival plus the pulses still to come, at period / window each); the
// expectation jumps to a prediction that is earlier and follows later ones
// slowly (1/16 of the difference per pulse), so it tracks the fastest
// transit and the probe's clock drift, not the jitter. Before any pulse arrives the
// backstop runs free at one step per period.
//
// Pure logic: no clock, thread or transport; the caller passes times on
// CLOCK_MONOTONIC in ns (the engine app's control thread, and the
// simulation's loop in simulated time, sim/shot_simulation.h). Add(), Due() and Take() neither allocate nor throw.

#include <algorithm>
#include <array>
#include <cstdint>
#include <limits>

#include "retherm/oa/oa_sample.h"

namespace retherm::engine {

/// One OA sample as the receive thread got it.
struct ReceivedSample {
  oa::OaSample sample;          ///< seq, amplitude, pulse energy, receipt_us
  std::int64_t probe_us = 0;    ///< the probe's time stamp of the pulse, us (its clock)
  std::int64_t receipt_ns = 0;  ///< receipt, ns on the engine's CLOCK_MONOTONIC
};

/// Why a control step runs.
enum class StepTrigger : int {
  kNone = 0,    ///< not yet due
  kSample,      ///< the last pulse of its group arrived
  kGroupEnded,  ///< a later group began; the group's last pulse was lost
  kClock,       ///< backstop deadline: the group is late or lost
};

inline const char* ToString(StepTrigger t) {
  switch (t) {
    case StepTrigger::kNone:
      return "none";
    case StepTrigger::kSample:
      return "sample";
    case StepTrigger::kGroupEnded:
      return "group_ended";
    case StepTrigger::kClock:
      return "clock";
  }
  return "?";
}

class ProbeLock {
 public:
  static constexpr int kCapacity = 64;
  /// Pulse counters beyond this (285,000 years at 1 kHz) or negative are not a
  /// probe's: such a sample is refused before it reaches the lock or the engine.
  static constexpr std::int64_t kMaxSeq = std::int64_t{1} << 53;

  /// Whether `seq` can be a probe's pulse counter.
  static constexpr bool PlausibleSeq(std::int64_t seq) noexcept { return seq >= 0 && seq < kMaxSeq; }

  /// `window` pulses per period of `period_ns`; the backstop fires `slack_ns`
  /// after the expected arrival of a group's last pulse; free-running steps
  /// start at `start_ns` + period.
  ///
  /// With `follow_probe` false the lock is off: steps run on the clock alone,
  /// every period from `start_ns` (the engine's former free-running tick,
  /// kept for comparison), each on all samples that arrived.
  ProbeLock(int window, std::int64_t period_ns, std::int64_t slack_ns, std::int64_t start_ns,
            bool follow_probe = true) noexcept
      : window_(window < 1 ? 1 : window),
        period_ns_(period_ns),
        slack_ns_(follow_probe ? slack_ns : 0),
        follow_probe_(follow_probe) {
    anchor_group_ = 0;
    anchor_ns_ = start_ns + period_ns_ - slack_ns_;
    last_step_ns_ = start_ns;  // the first step is due a period after the start at the latest
  }

  /// Whether the receive thread should wake the control thread for pulse
  /// `seq` that follows `previous_seq` (-1: none): it completes a group, or
  /// it begins a new group while the previous one was left incomplete, or the
  /// counter went back.
  static bool Rings(std::int64_t seq, std::int64_t previous_seq, int window) noexcept {
    if (window <= 1 || Mod(seq, window) == window - 1) return true;
    if (previous_seq < 0) return false;
    if (seq <= previous_seq) return true;
    return Div(seq, window) != Div(previous_seq, window) && Mod(previous_seq, window) != window - 1;
  }

  /// Stage a received sample for the next step. When the stage is full the
  /// oldest sample is dropped (counted).
  void Add(const ReceivedSample& s) noexcept {
    if (!PlausibleSeq(s.sample.seq)) {  // the caller refuses these; never trust it here
      ++dropped_;
      return;
    }
    const std::int64_t g = Div(s.sample.seq, window_);
    if (!follow_probe_) {
      Stage(s, false);
      return;
    }
    const bool far = have_sample_ && (g < next_group_ - 1 || g > next_group_ + kResyncGroups);
    if (far && !(far_pending_ && s.sample.seq == far_seq_ + 1)) {
      // A pulse counter far from the one followed: a probe that restarted or
      // jumped, a second probe, or a wild value. It rides with the next step
      // (the engine judges the sequence) but moves nothing here, unless the
      // next pulse continues it with no pulse of the followed numbering in
      // between.
      far_pending_ = true;
      far_seq_ = s.sample.seq;
      Stage(s, true);
      return;
    }
    if (far || !have_sample_) {
      // First pulse, or a counter that restarted or jumped, confirmed by two
      // consecutive pulses: renumber the groups, take the phase from this pulse.
      if (have_sample_) ++resyncs_;
      for (int i = 0; i < count_; ++i) stale_flag_[(head_ + i) % kCapacity] = true;
      Resync(g);
      have_sample_ = true;
      locked_ = false;
    } else if (empty_wait_ && g > next_group_) {
      // The group a backstop step found empty was lost, not late: the probe
      // has moved on; the deadline (already moved by that step) stays.
      Resync(g);
    }
    far_pending_ = false;
    empty_wait_ = empty_wait_ && g < next_group_;
    // Every pulse of a group still to come tells when its last pulse is due.
    if (g >= next_group_) Follow(g, s.receipt_ns + (window_ - 1 - Mod(s.sample.seq, window_)) * period_ns_ / window_);
    Stage(s, false);
  }

  /// Whether a step is due at `now_ns`, and why.
  StepTrigger Due(std::int64_t now_ns) const noexcept {
    if (!follow_probe_) return now_ns >= deadline_ns() ? StepTrigger::kClock : StepTrigger::kNone;
    std::int64_t complete = kNoGroup, later = kNoGroup;
    Scan(&complete, &later);
    if (complete != kNoGroup) return StepTrigger::kSample;
    if (later != kNoGroup) return StepTrigger::kGroupEnded;
    return now_ns >= deadline_ns() ? StepTrigger::kClock : StepTrigger::kNone;
  }

  /// The backstop deadline of the next step, ns: the expected arrival of the
  /// group's last pulse plus the slack, and never later than one period plus
  /// the slack after the previous step, whatever the probe claimed.
  std::int64_t deadline_ns() const noexcept {
    const std::int64_t locked = Expected(next_group_) + slack_ns_;
    return std::min(locked, last_step_ns_ + period_ns_ + slack_ns_);
  }

  /// Take the samples of the step that `trigger` (from Due()) made due, in
  /// arrival order, into `out` (room for kCapacity); returns how many. Moves
  /// the lock on to the next group; groups skipped at once (a stall) count
  /// as missed periods.
  int Take(StepTrigger trigger, std::int64_t now_ns, ReceivedSample* out) noexcept {
    std::int64_t complete = kNoGroup, later = kNoGroup;
    Scan(&complete, &later);
    std::int64_t step_group = next_group_;
    if (trigger == StepTrigger::kSample && complete != kNoGroup) {
      step_group = complete;
    } else if (trigger == StepTrigger::kGroupEnded && later != kNoGroup) {
      step_group = later - 1;
    }
    // A backstop that woke more than a period late (a stall): those periods
    // passed without a step.
    std::int64_t late_periods = 0;
    if (trigger == StepTrigger::kClock && now_ns - deadline_ns() > period_ns_) {
      late_periods = (now_ns - deadline_ns()) / period_ns_;
    }
    has_trigger_sample_ = false;
    last_step_ns_ = now_ns;
    if (!follow_probe_) {
      for (int i = 0; i < count_; ++i) out[i] = stage_[(head_ + i) % kCapacity];
      const int n = count_;
      count_ = 0;
      anchor_ns_ += (1 + late_periods) * period_ns_;
      missed_ += late_periods;
      return n;
    }
    bool own_group = false;  // a sample of the group(s) this step is for
    int n = 0, kept = 0;
    for (int i = 0; i < count_; ++i) {
      const ReceivedSample& s = stage_[(head_ + i) % kCapacity];
      const std::int64_t g = Div(s.sample.seq, window_);
      const bool stale = stale_flag_[(head_ + i) % kCapacity];
      if (stale || g <= step_group) {
        out[n++] = s;
        own_group = own_group || (!stale && g >= next_group_);
        if (trigger == StepTrigger::kSample && s.sample.seq == step_group * window_ + window_ - 1) {
          trigger_sample_ = s;
          has_trigger_sample_ = true;
        }
      } else {
        stage_[(head_ + kept) % kCapacity] = s;  // kept in order (kept <= i)
        stale_flag_[(head_ + kept) % kCapacity] = false;
        ++kept;
      }
    }
    count_ = kept;
    if (trigger == StepTrigger::kClock && !own_group) {
      // Nothing of the group came: it is late or lost. Wait for it one (or,
      // after a stall, several) periods later under the same number.
      anchor_ns_ += (1 + late_periods) * period_ns_;
      missed_ += late_periods;
      empty_wait_ = true;
      return n;
    }
    missed_ += step_group - next_group_ + late_periods;
    next_group_ = step_group + 1 + late_periods;
    empty_wait_ = false;
    return n;
  }

  /// The pulse that completed the group of the last Take() (kSample only).
  bool has_trigger_sample() const noexcept { return has_trigger_sample_; }
  const ReceivedSample& trigger_sample() const noexcept { return trigger_sample_; }
  /// Whether the expected arrival comes from observed pulses yet.
  bool locked() const noexcept { return locked_; }
  std::int64_t missed_periods() const noexcept { return missed_; }
  std::int64_t resyncs() const noexcept { return resyncs_; }
  std::int64_t dropped() const noexcept { return dropped_; }
  int staged() const noexcept { return count_; }

 private:
  static constexpr std::int64_t kNoGroup = std::numeric_limits<std::int64_t>::min();
  static constexpr std::int64_t kResyncGroups = 1000;

  static std::int64_t Div(std::int64_t a, int b) noexcept {  // floor division
    const std::int64_t q = a / b;
    return (a % b != 0 && a < 0) ? q - 1 : q;
  }
  static int Mod(std::int64_t a, int b) noexcept { return static_cast<int>(a - Div(a, b) * b); }

  std::int64_t Expected(std::int64_t group) const noexcept { return anchor_ns_ + (group - anchor_group_) * period_ns_; }

  void Stage(const ReceivedSample& s, bool stale) noexcept {
    if (count_ == kCapacity) {
      head_ = (head_ + 1) % kCapacity;
      --count_;
      ++dropped_;
    }
    stage_[(head_ + count_) % kCapacity] = s;
    stale_flag_[(head_ + count_) % kCapacity] = stale;
    ++count_;
  }

  void Resync(std::int64_t group) noexcept {
    anchor_ns_ = Expected(next_group_);
    anchor_group_ = group;
    next_group_ = group;
  }

  // The phase lock: the expected arrival of `group`'s last pulse moves to
  // `arrival_ns` at once if that is earlier, else by 1/16 of the difference.
  void Follow(std::int64_t group, std::int64_t arrival_ns) noexcept {
    const std::int64_t expected = Expected(group);
    const std::int64_t error = arrival_ns - expected;
    anchor_group_ = group;
    if (!locked_ || error < 0) {
      anchor_ns_ = arrival_ns;
    } else {
      anchor_ns_ = expected + error / 16;
    }
    locked_ = true;
  }

  void Scan(std::int64_t* complete, std::int64_t* later) const noexcept {
    for (int i = 0; i < count_; ++i) {
      if (stale_flag_[(head_ + i) % kCapacity]) continue;  // rides along, triggers nothing
      const std::int64_t seq = stage_[(head_ + i) % kCapacity].sample.seq;
      const std::int64_t g = Div(seq, window_);
      if (g < next_group_) continue;  // late sample of a stepped group: rides along
      if (Mod(seq, window_) == window_ - 1) *complete = std::max(*complete, g);
      if (g > next_group_) *later = std::max(*later, g);
    }
  }

  int window_;
  std::int64_t period_ns_, slack_ns_;
  bool follow_probe_;
  std::int64_t anchor_group_ = 0, anchor_ns_ = 0;
  std::int64_t next_group_ = 0;
  bool have_sample_ = false, locked_ = false;
  bool empty_wait_ = false;  // the last step was a backstop that found nothing of next_group_
  std::array<ReceivedSample, kCapacity> stage_{};
  int head_ = 0, count_ = 0;
  std::array<bool, kCapacity> stale_flag_{};  // staged under another numbering: delivered, never a trigger
  bool far_pending_ = false;                  // the last pulse had a counter far from the one followed ...
  std::int64_t far_seq_ = 0;                  // ... this one
  std::int64_t last_step_ns_ = 0;             // when the previous step was taken (the start before the first)
  ReceivedSample trigger_sample_{};
  bool has_trigger_sample_ = false;
  std::int64_t missed_ = 0, resyncs_ = 0, dropped_ = 0;
};

}  // namespace retherm::engine
