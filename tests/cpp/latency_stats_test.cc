// Tests of the apps' latency histogram (realtime.h).

#include <gtest/gtest.h>

#include <cstdint>
#include <memory>

#include "realtime.h"

namespace retherm::apps {
namespace {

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
  for (int i = 0; i < 90; ++i) s->Add(12'000);  // 12 us
  for (int i = 0; i < 9; ++i) s->Add(40'000);   // 40 us
  s->Add(3'000'000);                            // a 3 ms stall
  EXPECT_EQ(s->QuantileUs(0.5), 12.0);
  EXPECT_EQ(s->QuantileUs(0.95), 40.0);
  EXPECT_EQ(s->QuantileUs(1.0), 3000.0);
  EXPECT_DOUBLE_EQ(s->max_us(), 3000.0);
}

TEST(LatencyStatsTest, OutOfRangeValuesGoToTheEndBins) {
  auto s = std::make_unique<LatencyStats>();
  s->Add(-5000);       // negative: bin 0
  s->Add(50'000'000);  // 50 ms: the last bin
  EXPECT_EQ(s->count(), 2);
  EXPECT_EQ(s->QuantileUs(0.0), 0.0);
  EXPECT_EQ(s->QuantileUs(1.0), static_cast<double>(LatencyStats::kBins - 1));
  EXPECT_DOUBLE_EQ(s->max_us(), 50'000.0);  // the maximum keeps the true value
}

}  // namespace
}  // namespace retherm::apps
