// Tests of the apps' header-only helpers: the LCM URL policy (lcm_url.h) and
// the latency histogram (realtime.h). The SPSC queue has spsc_queue_test.cc.

#include <cstdint>
#include <memory>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "lcm_url.h"
#include "realtime.h"

namespace retherm::apps {
namespace {

using ::testing::HasSubstr;
using ::testing::IsEmpty;
using ::testing::Not;

TEST(LcmUrlTest, AcceptsTheDefaultAndOtherLocalGroups) {
  EXPECT_THAT(CheckLcmUrl("udpm://239.255.76.67:7667?ttl=0"), IsEmpty());
  EXPECT_THAT(CheckLcmUrl(kDefaultLcmUrl), IsEmpty());
  EXPECT_THAT(CheckLcmUrl("udpm://239.255.0.1:1?ttl=0"), IsEmpty());
  EXPECT_THAT(CheckLcmUrl("udpm://239.255.255.255:65535?ttl=0"), IsEmpty());
  // Other options are passed through as long as ttl=0 is among them.
  EXPECT_THAT(CheckLcmUrl("udpm://239.255.76.67:7667?recv_buf_size=2097152&ttl=0"), IsEmpty());
  EXPECT_THAT(CheckLcmUrl("udpm://239.255.76.67:7667?ttl=0&recv_buf_size=2097152"), IsEmpty());
}

TEST(LcmUrlTest, RefusesTtlOtherThanZero) {
  EXPECT_THAT(CheckLcmUrl("udpm://239.255.76.67:7667?ttl=1"), HasSubstr("ttl=0"));
  EXPECT_THAT(CheckLcmUrl("udpm://239.255.76.67:7667?ttl=10"), Not(IsEmpty()));
  EXPECT_THAT(CheckLcmUrl("udpm://239.255.76.67:7667?ttl=00"), Not(IsEmpty()));
  EXPECT_THAT(CheckLcmUrl("udpm://239.255.76.67:7667?xttl=0"), Not(IsEmpty()));
  EXPECT_THAT(CheckLcmUrl("udpm://239.255.76.67:7667?ttl=0x"), Not(IsEmpty()));
}

TEST(LcmUrlTest, RefusesAMissingTtl) {
  EXPECT_THAT(CheckLcmUrl("udpm://239.255.76.67:7667"), Not(IsEmpty()));
  EXPECT_THAT(CheckLcmUrl("udpm://239.255.76.67:7667?"), Not(IsEmpty()));
  EXPECT_THAT(CheckLcmUrl("udpm://239.255.76.67:7667?recv_buf_size=2097152"), Not(IsEmpty()));
  EXPECT_THAT(CheckLcmUrl("udpm://"), Not(IsEmpty()));
  EXPECT_THAT(CheckLcmUrl(""), Not(IsEmpty()));
}

TEST(LcmUrlTest, RefusesGroupsOutside239Dot255) {
  EXPECT_THAT(CheckLcmUrl("udpm://224.0.0.1:7667?ttl=0"), HasSubstr("not allowed"));
  EXPECT_THAT(CheckLcmUrl("udpm://127.0.0.1:7667?ttl=0"), HasSubstr("not allowed"));
  EXPECT_THAT(CheckLcmUrl("udpm://239.254.76.67:7667?ttl=0"), Not(IsEmpty()));
  EXPECT_THAT(CheckLcmUrl("udpm://10.0.0.1:7667?ttl=0"), Not(IsEmpty()));
}

TEST(LcmUrlTest, RefusesOtherProviders) {
  EXPECT_THAT(CheckLcmUrl("udp://239.255.76.67:7667?ttl=0"), HasSubstr("not allowed"));
  EXPECT_THAT(CheckLcmUrl("tcpq://localhost:7700"), HasSubstr("not allowed"));
  EXPECT_THAT(CheckLcmUrl("tcpq://239.255.76.67:7667?ttl=0"), Not(IsEmpty()));
  EXPECT_THAT(CheckLcmUrl("memq://"), HasSubstr("not allowed"));
  EXPECT_THAT(CheckLcmUrl("file:///tmp/log?mode=w"), Not(IsEmpty()));
  EXPECT_THAT(CheckLcmUrl(" udpm://239.255.76.67:7667?ttl=0"), Not(IsEmpty()));
}

TEST(LcmUrlTest, RefusesInvalidAddressesAndPorts) {
  EXPECT_THAT(CheckLcmUrl("udpm://239.255.300.1:7667?ttl=0"), HasSubstr("invalid group address or port"));
  EXPECT_THAT(CheckLcmUrl("udpm://239.255.1.256:7667?ttl=0"), Not(IsEmpty()));
  EXPECT_THAT(CheckLcmUrl("udpm://239.255.1.1:65536?ttl=0"), Not(IsEmpty()));
  EXPECT_THAT(CheckLcmUrl("udpm://239.255.1.1:0?ttl=0"), Not(IsEmpty()));
  EXPECT_THAT(CheckLcmUrl("udpm://239.255.1.1?ttl=0"), Not(IsEmpty()));        // no port
  EXPECT_THAT(CheckLcmUrl("udpm://239.255.1.1:123456?ttl=0"), Not(IsEmpty()));  // 6 digits
  EXPECT_THAT(CheckLcmUrl("udpm://239.255.1:7667?ttl=0"), Not(IsEmpty()));
}

TEST(LcmUrlTest, RefusesATtlThatLcmWouldOverride) {
  // lcm_parse_url() (lcm/lcm.c) splits the options on both ',' and '&' and
  // stores them in a GHashTable, so a later ttl replaces an earlier one: LCM
  // would send these with ttl=1, off this host.
  EXPECT_THAT(CheckLcmUrl("udpm://239.255.76.67:7667?ttl=0&ttl=1"), Not(IsEmpty()));
  EXPECT_THAT(CheckLcmUrl("udpm://239.255.76.67:7667?ttl=0&recv_buf_size=1,ttl=1"), Not(IsEmpty()));
}

TEST(LatencyStatsTest, EmptyHistogram) {
  LatencyStats s;
  EXPECT_EQ(s.count(), 0);
  EXPECT_EQ(s.QuantileUs(0.5), 0.0);
  EXPECT_EQ(s.max_us(), 0.0);
}

TEST(LatencyStatsTest, QuantilesOfOneToHundredMicroseconds) {
  auto s = std::make_unique<LatencyStats>();  // 160 kB: not on the stack
  // 1, 2, ..., 100 us, added out of order, each with a sub-us remainder.
  for (int i = 100; i >= 1; --i) s->Add(static_cast<std::int64_t>(i) * 1000 + 999);
  EXPECT_EQ(s->count(), 100);
  // The q-quantile is the value of rank floor(q (n - 1)), 0-based.
  EXPECT_EQ(s->QuantileUs(0.0), 1.0);
  EXPECT_EQ(s->QuantileUs(0.5), 50.0);   // rank 49
  EXPECT_EQ(s->QuantileUs(0.9), 90.0);   // rank 89
  EXPECT_EQ(s->QuantileUs(0.99), 99.0);  // rank 98
  EXPECT_EQ(s->QuantileUs(1.0), 100.0);
  EXPECT_DOUBLE_EQ(s->max_us(), 100.999);
}

TEST(LatencyStatsTest, SkewedData) {
  auto s = std::make_unique<LatencyStats>();
  for (int i = 0; i < 90; ++i) s->Add(12'000);    // 12 us
  for (int i = 0; i < 9; ++i) s->Add(40'000);     // 40 us
  s->Add(3'000'000);                              // a 3 ms stall
  EXPECT_EQ(s->QuantileUs(0.5), 12.0);
  EXPECT_EQ(s->QuantileUs(0.95), 40.0);
  EXPECT_EQ(s->QuantileUs(1.0), 3000.0);
  EXPECT_DOUBLE_EQ(s->max_us(), 3000.0);
}

TEST(LatencyStatsTest, OutOfRangeValuesGoToTheEndBins) {
  auto s = std::make_unique<LatencyStats>();
  s->Add(-5000);        // negative: bin 0
  s->Add(50'000'000);   // 50 ms: the last bin
  EXPECT_EQ(s->count(), 2);
  EXPECT_EQ(s->QuantileUs(0.0), 0.0);
  EXPECT_EQ(s->QuantileUs(1.0), static_cast<double>(LatencyStats::kBins - 1));
  EXPECT_DOUBLE_EQ(s->max_us(), 50'000.0);  // the maximum keeps the true value
}

}  // namespace
}  // namespace retherm::apps
