// Tests of the plant's command-source arbiter (cpp/apps/source_arbiter.h):
// one source drives the laser; a second one beside it holds the laser off
// for both until one has been silent for the watchdog time; the owner may
// then drive alone, a source that appeared beside it never.

#include "source_arbiter.h"

#include <gtest/gtest.h>

#include <cstdint>

namespace retherm::apps {
namespace {

constexpr std::int64_t kWatchdogUs = 5000;
constexpr std::int64_t kA = 1001, kB = 2003;

TEST(SourceArbiterTest, OneSourceAlwaysDrives) {
  SourceArbiter a(kWatchdogUs);
  EXPECT_FALSE(a.has_owner());
  for (std::int64_t t = 0; t < 100000; t += 1000) EXPECT_TRUE(a.Accept(kA, t)) << t;
  EXPECT_TRUE(a.has_owner());
  EXPECT_EQ(a.owner(), kA);
  EXPECT_EQ(a.conflicts(), 0);
  // Silent far beyond the watchdog, then back: still the same, no conflict.
  EXPECT_TRUE(a.Accept(kA, 10'000'000));
  EXPECT_EQ(a.conflicts(), 0);
}

TEST(SourceArbiterTest, TwoActiveSourcesHoldTheLaserOffForBoth) {
  SourceArbiter a(kWatchdogUs);
  EXPECT_TRUE(a.Accept(kA, 0));
  EXPECT_TRUE(a.Accept(kA, 1000));
  EXPECT_FALSE(a.Accept(kB, 1500));  // a second engine appears
  EXPECT_EQ(a.conflicts(), 1);
  EXPECT_FALSE(a.Accept(kA, 2000));  // the owner is held off too
  EXPECT_FALSE(a.Accept(kB, 2500));
  EXPECT_EQ(a.conflicts(), 1);  // the same conflict, counted once
  EXPECT_EQ(a.owner(), kA);
}

TEST(SourceArbiterTest, TheOwnerDrivesAgainOnceTheOtherIsSilentForTheWatchdogTime) {
  SourceArbiter a(kWatchdogUs);
  EXPECT_TRUE(a.Accept(kA, 0));
  EXPECT_FALSE(a.Accept(kB, 1000));
  EXPECT_FALSE(a.Accept(kA, 1000 + kWatchdogUs));     // exactly the watchdog time: still active
  EXPECT_TRUE(a.Accept(kA, 1000 + kWatchdogUs + 1));  // just beyond: B is gone
  EXPECT_EQ(a.owner(), kA);
  EXPECT_FALSE(a.Accept(kB, 7000));  // B comes back beside A: the laser is held off again,
  EXPECT_FALSE(a.Accept(kA, 8000));
  EXPECT_EQ(a.conflicts(), 1);  // but the same second source is not a new conflict
  constexpr std::int64_t kC = 3005;
  EXPECT_FALSE(a.Accept(kC, 9000));  // another one is
  EXPECT_EQ(a.conflicts(), 2);
}

TEST(SourceArbiterTest, ASourceThatAppearedBesideTheOwnerNeverTakesOver) {
  // A rogue publishing while the engine runs, then through the engine's stall: the laser stays off for it.
  SourceArbiter a(kWatchdogUs);
  EXPECT_TRUE(a.Accept(kA, 0));
  EXPECT_FALSE(a.Accept(kB, 1000));
  EXPECT_FALSE(a.Accept(kB, 4000));
  // A's last command was at 0: at 5001 it is silent for longer than the watchdog, and B is still refused.
  EXPECT_FALSE(a.Accept(kB, kWatchdogUs + 1));
  EXPECT_FALSE(a.Accept(kB, 100000));
  EXPECT_EQ(a.owner(), kA);
  EXPECT_EQ(a.conflicts(), 1);
  // The engine comes back: it drives once B has been silent for the watchdog time.
  EXPECT_TRUE(a.Accept(kA, 100000 + kWatchdogUs + 1));
}

TEST(SourceArbiterTest, ANewSourceTakesOverOnceTheOwnerIsSilent) {
  // An engine restarted with a new source id, after the old one went silent.
  SourceArbiter a(kWatchdogUs);
  EXPECT_TRUE(a.Accept(kA, 0));
  EXPECT_TRUE(a.Accept(kB, kWatchdogUs + 1));
  EXPECT_EQ(a.owner(), kB);
  EXPECT_TRUE(a.Accept(kB, 8000));
  EXPECT_EQ(a.conflicts(), 0);
  EXPECT_FALSE(a.Accept(kA, 9000));  // now A is the second source
  EXPECT_EQ(a.conflicts(), 1);
}

TEST(SourceArbiterTest, SourceIdZeroIsASourceLikeAnyOther) {
  // 0 is not "no source": a sender with id 0 beside an engine holds the laser off.
  SourceArbiter a(kWatchdogUs);
  EXPECT_TRUE(a.Accept(kA, 0));
  EXPECT_FALSE(a.Accept(0, 1000));
  EXPECT_FALSE(a.Accept(kA, 2000));
  EXPECT_EQ(a.conflicts(), 1);
  // And one that owns the laser is followed like any other.
  SourceArbiter b(kWatchdogUs);
  EXPECT_TRUE(b.Accept(0, 0));
  EXPECT_TRUE(b.has_owner());
  EXPECT_EQ(b.owner(), 0);
  EXPECT_FALSE(b.Accept(kA, 1000));
  EXPECT_EQ(b.conflicts(), 1);
}

TEST(SourceArbiterTest, AThirdSourceIsAConflictToo) {
  SourceArbiter a(kWatchdogUs);
  constexpr std::int64_t kC = 3005;
  EXPECT_TRUE(a.Accept(kA, 0));
  EXPECT_FALSE(a.Accept(kB, 100));
  EXPECT_FALSE(a.Accept(kC, 200));
  EXPECT_EQ(a.conflicts(), 2);
  EXPECT_FALSE(a.Accept(kA, 300));
}

}  // namespace
}  // namespace retherm::apps
