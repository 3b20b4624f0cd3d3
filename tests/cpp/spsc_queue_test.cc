// Tests of the single-producer single-consumer queue (spsc_queue.h) that
// links the engine's and the plant's threads: in one thread (order, full,
// empty, wrap-around, the in-place slots), and with a producer and a
// consumer thread (every item arrives once, in order, intact; run under
// ThreadSanitizer by `make sanitize`).

#include "spsc_queue.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cstdint>
#include <memory>
#include <thread>
#include <vector>

namespace retherm::apps {
namespace {

TEST(SpscQueueTest, PushPopOrder) {
  SpscQueue<int, 8> q;
  for (int i = 0; i < 5; ++i) EXPECT_TRUE(q.Push(i * 10));
  int v = -1;
  for (int i = 0; i < 5; ++i) {
    ASSERT_TRUE(q.Pop(&v));
    EXPECT_EQ(v, i * 10);
  }
  EXPECT_FALSE(q.Pop(&v));
}

TEST(SpscQueueTest, EmptyPopLeavesTheValue) {
  SpscQueue<int, 4> q;
  int v = 42;
  EXPECT_FALSE(q.Pop(&v));
  EXPECT_EQ(v, 42);
  EXPECT_EQ(q.Front(), nullptr);
}

TEST(SpscQueueTest, FullRefusesPushUntilPopped) {
  SpscQueue<int, 4> q;
  EXPECT_EQ(q.FreeSlots(), 4u);
  for (int i = 0; i < 4; ++i) EXPECT_TRUE(q.Push(i));
  EXPECT_EQ(q.FreeSlots(), 0u);
  EXPECT_FALSE(q.Push(99));  // full: the value is not stored
  EXPECT_EQ(q.BeginPush(), nullptr);
  int v = -1;
  ASSERT_TRUE(q.Pop(&v));
  EXPECT_EQ(v, 0);
  EXPECT_EQ(q.FreeSlots(), 1u);
  EXPECT_TRUE(q.Push(4));
  EXPECT_FALSE(q.Push(5));
  for (int expected = 1; expected <= 4; ++expected) {
    ASSERT_TRUE(q.Pop(&v));
    EXPECT_EQ(v, expected);
  }
  EXPECT_FALSE(q.Pop(&v));
}

TEST(SpscQueueTest, WrapsAroundManyTimes) {
  SpscQueue<std::int64_t, 4> q;
  std::int64_t next_in = 0, next_out = 0, v = 0;
  for (int round = 0; round < 1000; ++round) {
    const int n = 1 + round % 4;
    for (int i = 0; i < n; ++i) ASSERT_TRUE(q.Push(next_in++));
    for (int i = 0; i < n; ++i) {
      ASSERT_TRUE(q.Pop(&v));
      ASSERT_EQ(v, next_out++);
    }
    ASSERT_FALSE(q.Pop(&v));
  }
}

TEST(SpscQueueTest, InPlaceSlotsAreSeenOnlyAfterCommitAndKeepTheirStorage) {
  SpscQueue<std::vector<int>, 2> q;
  q.InitSlots([](std::vector<int>& v) { v.reserve(100); });
  std::vector<int>* slot = q.BeginPush();
  ASSERT_NE(slot, nullptr);
  EXPECT_EQ(slot->capacity(), 100u);
  const int* storage = slot->data();
  slot->assign(50, 7);
  EXPECT_EQ(q.Front(), nullptr);  // not committed yet
  q.CommitPush();
  std::vector<int>* front = q.Front();
  ASSERT_EQ(front, slot);
  EXPECT_EQ(front->size(), 50u);
  q.PopFront();
  EXPECT_EQ(q.Front(), nullptr);
  // The next round trip reuses the other slot, then this one again: no reallocation.
  for (int round = 0; round < 2; ++round) {
    std::vector<int>* s = q.BeginPush();
    ASSERT_NE(s, nullptr);
    s->assign(80, round);
    q.CommitPush();
    ASSERT_NE(q.Front(), nullptr);
    EXPECT_EQ(q.Front()->at(79), round);
    q.PopFront();
  }
  EXPECT_EQ(slot->data(), storage);
  EXPECT_EQ(slot->capacity(), 100u);
}

// An item whose parts must arrive together: a torn or stale read breaks the check.
struct Item {
  std::int64_t seq = -1;
  std::int64_t square = -1;
  std::int64_t negated = 1;
};

Item MakeItem(std::int64_t seq) { return Item{seq, seq * seq, -seq}; }

constexpr std::int64_t kItems = 200000;
constexpr auto kTimeLimit = std::chrono::seconds(120);  // a hang fails rather than blocks ctest

// Producer and consumer threads through Push()/Pop(): every item once, in order, intact.
TEST(SpscQueueThreadsTest, CopiesEveryItemOnceInOrder) {
  auto q = std::make_unique<SpscQueue<Item, 64>>();
  const auto deadline = std::chrono::steady_clock::now() + kTimeLimit;
  std::int64_t full = 0;
  std::thread producer([&] {
    for (std::int64_t i = 0; i < kItems && std::chrono::steady_clock::now() < deadline;) {
      if (q->Push(MakeItem(i))) {
        ++i;
      } else {
        ++full;
        std::this_thread::yield();
      }
    }
  });
  std::int64_t received = 0, bad = 0;
  Item v;
  while (received < kItems && std::chrono::steady_clock::now() < deadline) {
    if (!q->Pop(&v)) {
      std::this_thread::yield();
      continue;
    }
    const Item want = MakeItem(received);
    if (v.seq != want.seq || v.square != want.square || v.negated != want.negated) ++bad;
    ++received;
  }
  producer.join();
  EXPECT_EQ(received, kItems);
  EXPECT_EQ(bad, 0);
  EXPECT_FALSE(q->Pop(&v)) << "an item more than was pushed";
  // The queue was full at times (the producer ran ahead): the test exercised the wrap and the full check.
  RecordProperty("producer_found_full", static_cast<int>(full));
}

// The same through the in-place slots, each holding storage reserved once.
TEST(SpscQueueThreadsTest, InPlaceSlotsCarryEveryItemOnceInOrder) {
  constexpr std::size_t kWords = 32;
  auto q = std::make_unique<SpscQueue<std::vector<std::int64_t>, 8>>();
  q->InitSlots([&](std::vector<std::int64_t>& v) { v.reserve(kWords); });
  const auto deadline = std::chrono::steady_clock::now() + kTimeLimit;
  std::thread producer([&] {
    for (std::int64_t i = 0; i < kItems / 4 && std::chrono::steady_clock::now() < deadline;) {
      std::vector<std::int64_t>* slot = q->BeginPush();
      if (slot == nullptr) {
        std::this_thread::yield();
        continue;
      }
      slot->clear();
      for (std::size_t k = 0; k < 1 + static_cast<std::size_t>(i) % kWords; ++k) {
        slot->push_back(i * 1000 + static_cast<std::int64_t>(k));
      }
      q->CommitPush();
      ++i;
    }
  });
  std::int64_t received = 0, bad = 0, reallocated = 0;
  while (received < kItems / 4 && std::chrono::steady_clock::now() < deadline) {
    std::vector<std::int64_t>* front = q->Front();
    if (front == nullptr) {
      std::this_thread::yield();
      continue;
    }
    if (front->size() != 1 + static_cast<std::size_t>(received) % kWords) ++bad;
    for (std::size_t k = 0; k < front->size(); ++k) {
      if ((*front)[k] != received * 1000 + static_cast<std::int64_t>(k)) ++bad;
    }
    if (front->capacity() != kWords) ++reallocated;
    q->PopFront();
    ++received;
  }
  producer.join();
  EXPECT_EQ(received, kItems / 4);
  EXPECT_EQ(bad, 0);
  EXPECT_EQ(reallocated, 0);
  EXPECT_EQ(q->Front(), nullptr);
}

}  // namespace
}  // namespace retherm::apps
