// Tests of the control tick locked to the OA probe (probe_lock.h) and of the
// futex doorbell that wakes the control thread (doorbell.h).

#include "retherm/engine/probe_lock.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <thread>
#include <vector>

#include "doorbell.h"
#include "realtime.h"

namespace retherm::apps {

using engine::ProbeLock;
using engine::ReceivedSample;
using engine::StepTrigger;
namespace {

constexpr std::int64_t kPeriodNs = 1000000;  // 1 ms control period
constexpr std::int64_t kPulseNs = kPeriodNs / 3;
constexpr std::int64_t kSlackNs = 250000;
constexpr std::int64_t kTransitNs = 40000;  // probe -> engine

ReceivedSample Pulse(std::int64_t seq, std::int64_t t0_ns, std::int64_t extra_ns = 0) {
  ReceivedSample r;
  r.sample.seq = seq;
  r.sample.amplitude = 1.0;
  r.sample.pulse_energy_uj = 1.0;
  r.probe_us = (t0_ns + (seq + 1) * kPulseNs) / 1000;
  r.receipt_ns = t0_ns + (seq + 1) * kPulseNs + kTransitNs + extra_ns;
  r.sample.receipt_us = r.receipt_ns / 1000;
  return r;
}

/// Drives a ProbeLock like the engine's control thread: pulses arrive at
/// their receipt times, the lock is asked after each arrival and at each
/// deadline; records every step.
struct Step {
  StepTrigger trigger;
  std::int64_t at_ns;
  std::vector<std::int64_t> seqs;
};

class Driver {
 public:
  explicit Driver(ProbeLock* lock) : lock_(lock) {}

  /// Deliver `pulses` (in arrival order), running steps as they fall due,
  /// then run the clock until `until_ns`.
  void Run(const std::vector<ReceivedSample>& pulses, std::int64_t until_ns) {
    std::size_t next = 0;
    std::int64_t now = 0;
    while (true) {
      const std::int64_t arrival = next < pulses.size() ? pulses[next].receipt_ns : INT64_MAX;
      const std::int64_t deadline = lock_->deadline_ns();
      if (std::min(arrival, deadline) > until_ns) break;
      if (arrival <= deadline) {
        now = arrival;
        lock_->Add(pulses[next++]);
        // Several pulses arriving at once are all staged before the check.
        while (next < pulses.size() && pulses[next].receipt_ns == now) lock_->Add(pulses[next++]);
      } else {
        now = deadline;
      }
      StepTrigger t;
      while ((t = lock_->Due(now)) != StepTrigger::kNone) {
        std::array<ReceivedSample, ProbeLock::kCapacity> out{};
        const int n = lock_->Take(t, now, out.data());
        Step s{t, now, {}};
        for (int i = 0; i < n; ++i) s.seqs.push_back(out[static_cast<size_t>(i)].sample.seq);
        steps.push_back(s);
      }
    }
  }

  std::vector<Step> steps;

 private:
  ProbeLock* lock_;
};

std::vector<ReceivedSample> Pulses(std::int64_t first, std::int64_t last, std::int64_t t0_ns) {
  std::vector<ReceivedSample> v;
  for (std::int64_t q = first; q <= last; ++q) v.push_back(Pulse(q, t0_ns));
  return v;
}

std::vector<Step> StepsOn(const std::vector<Step>& steps, StepTrigger t) {
  std::vector<Step> out;
  for (const Step& s : steps) {
    if (s.trigger == t) out.push_back(s);
  }
  return out;
}

TEST(ProbeLockTest, RingsOnTheLastPulseOfAGroupAndOnAGroupLeftIncomplete) {
  EXPECT_FALSE(ProbeLock::Rings(0, -1, 3));
  EXPECT_FALSE(ProbeLock::Rings(1, 0, 3));
  EXPECT_TRUE(ProbeLock::Rings(2, 1, 3));
  EXPECT_FALSE(ProbeLock::Rings(3, 2, 3));   // a new group after a complete one
  EXPECT_TRUE(ProbeLock::Rings(3, 1, 3));    // pulse 2 was lost: group 0 is over
  EXPECT_TRUE(ProbeLock::Rings(7, 4, 3));    // pulse 5 lost
  EXPECT_TRUE(ProbeLock::Rings(0, 500, 3));  // the counter went back
  EXPECT_TRUE(ProbeLock::Rings(9, 8, 1));    // one pulse per period
}

TEST(ProbeLockTest, StepsRightAfterTheThirdPulseOfEachMillisecond) {
  // The probe's phase is arbitrary against the engine's start.
  const std::int64_t t0 = 123457;
  ProbeLock lock(3, kPeriodNs, kSlackNs, 0);
  Driver d(&lock);
  d.Run(Pulses(0, 599, t0), t0 + 200 * kPeriodNs + kPeriodNs / 2);
  const std::vector<Step> on_sample = StepsOn(d.steps, StepTrigger::kSample);
  ASSERT_EQ(on_sample.size(), 200u);
  EXPECT_TRUE(StepsOn(d.steps, StepTrigger::kGroupEnded).empty());
  // Before the first pulse the backstop ran free; from the first group on,
  // every step is on its third pulse, with exactly that group.
  for (const Step& s : d.steps) {
    if (s.trigger == StepTrigger::kClock) {
      EXPECT_LT(s.at_ns, t0 + kPeriodNs + kTransitNs);
    }
  }
  for (std::size_t g = 0; g < on_sample.size(); ++g) {
    const std::int64_t last = 3 * static_cast<std::int64_t>(g) + 2;
    ASSERT_EQ(on_sample[g].seqs.size(), 3u) << g;
    EXPECT_EQ(on_sample[g].seqs.back(), last);
    EXPECT_EQ(on_sample[g].at_ns, Pulse(last, t0).receipt_ns);
  }
  EXPECT_TRUE(lock.locked());
  EXPECT_EQ(lock.missed_periods(), 0);
  EXPECT_EQ(lock.staged(), 0);
}

TEST(ProbeLockTest, ALostFirstOrSecondPulseStillStepsOnTheThird) {
  const std::int64_t t0 = 0;
  std::vector<ReceivedSample> pulses;
  for (std::int64_t q = 0; q < 60; ++q) {
    if (q == 30 || q == 34) continue;  // the first of group 10, the second of group 11
    pulses.push_back(Pulse(q, t0));
  }
  ProbeLock lock(3, kPeriodNs, kSlackNs, 0);
  Driver d(&lock);
  d.Run(pulses, t0 + 20 * kPeriodNs + kPeriodNs / 2);
  const std::vector<Step> on_sample = StepsOn(d.steps, StepTrigger::kSample);
  ASSERT_EQ(on_sample.size(), 20u);
  EXPECT_EQ(on_sample[10].seqs, (std::vector<std::int64_t>{31, 32}));
  EXPECT_EQ(on_sample[11].seqs, (std::vector<std::int64_t>{33, 35}));
  EXPECT_EQ(lock.missed_periods(), 0);
}

TEST(ProbeLockTest, ALostThirdPulseStepsAtTheBackstopOnWhatArrived) {
  const std::int64_t t0 = 0;
  std::vector<ReceivedSample> pulses;
  for (std::int64_t q = 0; q < 60; ++q) {
    if (q != 32) pulses.push_back(Pulse(q, t0));
  }
  ProbeLock lock(3, kPeriodNs, kSlackNs, 0);
  Driver d(&lock);
  d.Run(pulses, t0 + 20 * kPeriodNs + kPeriodNs / 2);
  const std::vector<Step> on_clock = StepsOn(d.steps, StepTrigger::kClock);
  // The free-running steps before the first pulse, then group 10's backstop.
  ASSERT_FALSE(on_clock.empty());
  const Step& s = on_clock.back();
  EXPECT_EQ(s.seqs, (std::vector<std::int64_t>{30, 31}));
  EXPECT_EQ(s.at_ns, Pulse(32, t0).receipt_ns + kSlackNs);  // the expected arrival plus the slack
  // One step per millisecond: 19 on their third pulse, one on the clock.
  EXPECT_EQ(StepsOn(d.steps, StepTrigger::kSample).size(), 19u);
  EXPECT_EQ(lock.missed_periods(), 0);
}

TEST(ProbeLockTest, WithALongSlackALostThirdPulseStepsOnTheNextGroupsFirst) {
  const std::int64_t t0 = 0;
  std::vector<ReceivedSample> pulses;
  for (std::int64_t q = 0; q < 60; ++q) {
    if (q != 32) pulses.push_back(Pulse(q, t0));
  }
  ProbeLock lock(3, kPeriodNs, 600000, 0);  // the next group's first pulse comes first
  Driver d(&lock);
  d.Run(pulses, t0 + 20 * kPeriodNs + kPeriodNs / 2);
  const std::vector<Step> ended = StepsOn(d.steps, StepTrigger::kGroupEnded);
  ASSERT_EQ(ended.size(), 1u);
  EXPECT_EQ(ended[0].seqs, (std::vector<std::int64_t>{30, 31}));
  EXPECT_EQ(ended[0].at_ns, Pulse(33, t0).receipt_ns);
  EXPECT_EQ(StepsOn(d.steps, StepTrigger::kSample).size(), 19u);
}

TEST(ProbeLockTest, ALostGroupGivesOneBackstopStepAndNoExtraStep) {
  const std::int64_t t0 = 0;
  std::vector<ReceivedSample> pulses;
  for (std::int64_t q = 0; q < 60; ++q) {
    if (q < 30 || q > 32) pulses.push_back(Pulse(q, t0));  // group 10 lost whole
  }
  ProbeLock lock(3, kPeriodNs, kSlackNs, 0);
  Driver d(&lock);
  d.Run(pulses, t0 + 20 * kPeriodNs + kPeriodNs / 2);
  std::vector<Step> after;  // steps once the probe runs
  for (const Step& s : d.steps) {
    if (s.at_ns > Pulse(2, t0).receipt_ns) after.push_back(s);
  }
  ASSERT_EQ(after.size(), 19u);  // groups 1..19: one step each, none doubled
  EXPECT_EQ(after[9].trigger, StepTrigger::kClock);
  EXPECT_TRUE(after[9].seqs.empty());
  EXPECT_EQ(after[10].trigger, StepTrigger::kSample);
  EXPECT_EQ(after[10].seqs, (std::vector<std::int64_t>{33, 34, 35}));
  for (std::size_t i = 1; i < after.size(); ++i) {
    EXPECT_GT(after[i].at_ns - after[i - 1].at_ns, kPeriodNs / 2) << i;
  }
}

TEST(ProbeLockTest, ALateThirdPulseRidesWithTheNextStep) {
  const std::int64_t t0 = 0;
  std::vector<ReceivedSample> pulses;
  for (std::int64_t q = 0; q < 60; ++q) {
    // Pulse 32 comes 300 us late: after the backstop, before pulse 33.
    pulses.push_back(Pulse(q, t0, q == 32 ? 300000 : 0));
  }
  std::sort(pulses.begin(), pulses.end(),
            [](const ReceivedSample& a, const ReceivedSample& b) { return a.receipt_ns < b.receipt_ns; });
  ProbeLock lock(3, kPeriodNs, kSlackNs, 0);
  Driver d(&lock);
  d.Run(pulses, t0 + 20 * kPeriodNs + kPeriodNs / 2);
  const std::vector<Step> on_sample = StepsOn(d.steps, StepTrigger::kSample);
  ASSERT_EQ(on_sample.size(), 19u);
  EXPECT_EQ(StepsOn(d.steps, StepTrigger::kClock).back().seqs, (std::vector<std::int64_t>{30, 31}));
  EXPECT_EQ(on_sample[10].seqs, (std::vector<std::int64_t>{32, 33, 34, 35}));
}

TEST(ProbeLockTest, AStallOfTheEngineRunsOneStepOnTheNewestGroupAndCountsTheRest) {
  const std::int64_t t0 = 0;
  std::vector<ReceivedSample> pulses = Pulses(0, 59, t0);
  ProbeLock lock(3, kPeriodNs, kSlackNs, 0);
  Driver d(&lock);
  d.Run(std::vector<ReceivedSample>(pulses.begin(), pulses.begin() + 30), Pulse(29, t0).receipt_ns);
  // The engine was frozen while groups 10..14 arrived; it sees them at once.
  for (std::int64_t q = 30; q < 45; ++q) lock.Add(pulses[static_cast<size_t>(q)]);
  const std::int64_t now = Pulse(44, t0).receipt_ns + 10000;
  ASSERT_EQ(lock.Due(now), StepTrigger::kSample);
  std::array<ReceivedSample, ProbeLock::kCapacity> out{};
  EXPECT_EQ(lock.Take(StepTrigger::kSample, now, out.data()), 15);
  EXPECT_EQ(out[14].sample.seq, 44);
  EXPECT_EQ(lock.missed_periods(), 4);  // groups 10..13 had no step of their own
  EXPECT_EQ(lock.Due(now), StepTrigger::kNone);
  EXPECT_NEAR(lock.deadline_ns(), Pulse(47, t0).receipt_ns + kSlackNs, 2);  // back on the probe's phase
}

TEST(ProbeLockTest, ASilentProbeLeavesTheBackstopAtOneStepPerPeriod) {
  ProbeLock lock(3, kPeriodNs, kSlackNs, 0);
  Driver d(&lock);
  d.Run(Pulses(0, 29, 0), 40 * kPeriodNs);
  const std::vector<Step> on_clock = StepsOn(d.steps, StepTrigger::kClock);
  // 10 groups on their pulses, then 30 ms of silence on the clock.
  EXPECT_EQ(StepsOn(d.steps, StepTrigger::kSample).size(), 10u);
  ASSERT_GE(on_clock.size(), 29u);
  for (std::size_t i = 1; i < on_clock.size(); ++i) {
    EXPECT_EQ(on_clock[i].at_ns - on_clock[i - 1].at_ns, kPeriodNs);
  }
}

TEST(ProbeLockTest, ARestartedProbeIsFollowedFromItsNewPhase) {
  ProbeLock lock(3, kPeriodNs, kSlackNs, 0);
  Driver d(&lock);
  d.Run(Pulses(0, 299, 0), 100 * kPeriodNs + 500000);
  // A new probe process: its counter starts at 0 again, with another phase.
  const std::int64_t t1 = 105 * kPeriodNs + 610000;
  std::vector<ReceivedSample> again = Pulses(0, 299, t1);
  d.steps.clear();
  d.Run(again, t1 + 100 * kPeriodNs + 500000);
  EXPECT_EQ(lock.resyncs(), 1);
  const std::vector<Step> on_sample = StepsOn(d.steps, StepTrigger::kSample);
  // The backstop may take the first group of the new probe (it is never more
  // than a period after the previous step); every later one is on its pulse.
  ASSERT_GE(on_sample.size(), 99u);
  // Locked again: the last steps run on the third pulse of the new probe.
  EXPECT_EQ(on_sample.back().seqs.back(), 299);
  EXPECT_EQ(on_sample.back().at_ns, again.back().receipt_ns);
}

TEST(ProbeLockTest, ASampleWithAWildCounterDoesNotMoveTheDeadlineAway) {
  // Found by fuzzing: one sample far ahead, then the probe's own counter
  // again. The samples staged under the wild numbering must not set the
  // group the lock waits for.
  ProbeLock lock(3, kPeriodNs, 400000, 0);
  Driver d(&lock);
  d.Run(Pulses(0, 11, 0), Pulse(11, 0).receipt_ns);
  ReceivedSample wild = Pulse(12, 0);
  wild.sample.seq = 5373991;
  lock.Add(wild);
  std::vector<ReceivedSample> rest = Pulses(13, 59, 0);
  d.Run(rest, rest.back().receipt_ns);
  EXPECT_LT(lock.deadline_ns() - rest.back().receipt_ns, 2 * kPeriodNs);
  // Whatever the probe claims, the backstop is never more than a period (plus
  // the slack) after the previous step.
  ReceivedSample far = Pulse(60, 0);
  far.sample.seq = 60 + 3 * 900;  // 900 groups ahead: no resync
  lock.Add(far);
  EXPECT_LE(lock.deadline_ns(), d.steps.back().at_ns + kPeriodNs + 400000);
  EXPECT_EQ(lock.resyncs(), 0);  // one wild pulse moves nothing: it rides with a step
  // Back on the probe: the last groups ran on their third pulse.
  EXPECT_EQ(d.steps.back().trigger, StepTrigger::kSample);
  EXPECT_EQ(d.steps.back().seqs.back(), 59);
  EXPECT_FALSE(ProbeLock::PlausibleSeq(-1));
  EXPECT_FALSE(ProbeLock::PlausibleSeq(ProbeLock::kMaxSeq));
  EXPECT_TRUE(ProbeLock::PlausibleSeq(0));
}

TEST(ProbeLockTest, ASecondProbeInterleavedWithTheFirstDoesNotMoveTheLock) {
  // Two probes on one transport (the engine faults the shot on the sequence
  // going back): the lock stays with the first and does not count the other's
  // numbering as missed periods.
  ProbeLock lock(3, kPeriodNs, 400000, 0);
  std::vector<ReceivedSample> pulses;
  for (std::int64_t q = 0; q < 300; ++q) {
    pulses.push_back(Pulse(1000 + q, -1000 * kPulseNs));  // the first probe, counting from 1000
    ReceivedSample b = Pulse(q, 0);                       // the second, from 0, 0.1 ms later
    b.receipt_ns += 100000;
    pulses.push_back(b);
  }
  std::sort(pulses.begin(), pulses.end(),
            [](const ReceivedSample& a, const ReceivedSample& b) { return a.receipt_ns < b.receipt_ns; });
  Driver d(&lock);
  d.Run(pulses, pulses.back().receipt_ns + 100000);
  EXPECT_EQ(lock.resyncs(), 0);
  EXPECT_LE(lock.missed_periods(), 1);
  const std::vector<Step> on_sample = StepsOn(d.steps, StepTrigger::kSample);
  EXPECT_GE(on_sample.size(), 99u);
  std::size_t delivered = 0;
  for (const Step& st : d.steps) delivered += st.seqs.size();
  EXPECT_GE(delivered, 590u);  // the second probe's samples reach the engine too
}

TEST(ProbeLockTest, FollowsAProbeWhosePhaseDriftsLater) {
  // A probe clock 0.5 % slow: each group comes 5 us later than the last.
  ProbeLock lock(3, kPeriodNs, kSlackNs, 0);
  std::vector<ReceivedSample> pulses;
  for (std::int64_t q = 0; q < 3000; ++q) {
    ReceivedSample r = Pulse(q, 0);
    r.receipt_ns += q * 5000 / 3;
    pulses.push_back(r);
  }
  Driver d(&lock);
  d.Run(pulses, pulses.back().receipt_ns + 100000);
  std::size_t clock_after_start = 0;
  for (const Step& s : d.steps) {
    if (s.trigger == StepTrigger::kClock && s.at_ns > 10 * kPeriodNs) ++clock_after_start;
  }
  EXPECT_EQ(clock_after_start, 0u);
  EXPECT_EQ(StepsOn(d.steps, StepTrigger::kSample).size(), 1000u);
}

TEST(ProbeLockTest, ClockModeStepsEveryPeriodOnEverythingThatArrived) {
  ProbeLock lock(3, kPeriodNs, kSlackNs, 0, /*follow_probe=*/false);
  Driver d(&lock);
  d.Run(Pulses(0, 59, 123457), 21 * kPeriodNs);
  ASSERT_EQ(d.steps.size(), 21u);
  std::size_t delivered = 0;
  for (std::size_t i = 0; i < d.steps.size(); ++i) {
    EXPECT_EQ(d.steps[i].trigger, StepTrigger::kClock);
    EXPECT_EQ(d.steps[i].at_ns, static_cast<std::int64_t>(i + 1) * kPeriodNs);
    delivered += d.steps[i].seqs.size();
  }
  EXPECT_EQ(delivered, 60u);
}

TEST(DoorbellTest, ARingWakesTheWaiterLongBeforeItsDeadline) {
  Doorbell bell;
  std::atomic<bool> woke{false};
  const std::uint32_t seen = bell.Peek();
  std::thread waiter([&] {
    const std::int64_t deadline = MonotonicNs() + 5'000'000'000;  // 5 s
    while (bell.Peek() == seen && MonotonicNs() < deadline) bell.WaitUntil(seen, deadline);
    woke.store(bell.Peek() != seen);
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  const std::int64_t rang = MonotonicNs();
  bell.Ring();
  waiter.join();
  EXPECT_TRUE(woke.load());
  EXPECT_LT(MonotonicNs() - rang, 4'000'000'000);  // woken by the ring, not by the 5 s deadline
}

TEST(DoorbellTest, WaitReturnsAtTheDeadlineWithoutARing) {
  Doorbell bell;
  const std::int64_t deadline = MonotonicNs() + 20'000'000;  // 20 ms
  const std::uint32_t seen = bell.Peek();
  while (MonotonicNs() < deadline) bell.WaitUntil(seen, deadline);
  EXPECT_GE(MonotonicNs(), deadline);
  EXPECT_EQ(bell.Peek(), seen);
}

TEST(DoorbellTest, ARingBeforeTheWaitIsNotLost) {
  Doorbell bell;
  const std::uint32_t seen = bell.Peek();
  bell.Ring();  // between the check for work and the wait
  const std::int64_t before = MonotonicNs();
  bell.WaitUntil(seen, before + 5'000'000'000);
  EXPECT_LT(MonotonicNs() - before, 4'000'000'000);
}

TEST(DoorbellTest, ProducerAndConsumerThreadsHandOffEverySample) {
  // The engine's pattern: the producer pushes then rings; the consumer pops
  // everything, then sleeps on the bell until the next ring.
  Doorbell bell;
  constexpr int kCount = 20000;
  std::atomic<int> produced{0};
  std::atomic<bool> done{false};
  std::thread producer([&] {
    for (int i = 0; i < kCount; ++i) {
      produced.fetch_add(1, std::memory_order_release);
      bell.Ring();
      if (i % 64 == 0) std::this_thread::yield();
    }
    done.store(true);
    bell.Ring();
  });
  int consumed = 0;
  while (true) {
    const std::uint32_t seen = bell.Peek();
    consumed = produced.load(std::memory_order_acquire);
    if (done.load() && consumed == kCount) break;
    bell.WaitUntil(seen, MonotonicNs() + 1'000'000'000);
  }
  producer.join();
  EXPECT_EQ(consumed, kCount);
}

}  // namespace
}  // namespace retherm::apps
