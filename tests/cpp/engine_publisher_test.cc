// Tests of the engine's publisher side (cpp/apps/engine_publisher.h) over
// LCM's in-process queue (memq://): a shot's telemetry is published before
// its result, in batches stamped with the engine's source id; the status
// does not wait for the telemetry's rate; the thread's loop sends what was
// queued before it was told to stop.

#include "engine_publisher.h"

#include <gtest/gtest.h>

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "channels.h"
#include "lcm_decode.h"
#include "lcm_url.h"
#include "retherm/engine_status_t.hpp"
#include "retherm/engine_telemetry_t.hpp"
#include "retherm/shot_result_t.hpp"

namespace retherm::apps {
namespace {

constexpr std::int64_t kSourceId = 99;

/// The messages of one type that arrived, each also noted by `letter` in the shared `order`.
template <typename Message>
struct Inbox {
  void OnRaw(const lcm::ReceiveBuffer* rbuf) {
    Message m{};
    EXPECT_TRUE(Decode(rbuf, &m));
    messages.push_back(m);
    *order += letter;
  }
  char letter;
  std::string* order;
  std::vector<Message> messages;
};

class EnginePublisherTest : public ::testing::Test {
 protected:
  EnginePublisherTest() : outbox_(std::make_unique<Outbox>()), queue_(std::make_unique<TelemetryQueue>()) {
    EXPECT_EQ(CheckLcmUrl("memq://", /*allow_memq=*/true), "");
    lcm_ = std::make_unique<lcm::LCM>("memq://");
    using TelemetryInbox = Inbox<retherm::engine_telemetry_t>;
    using ResultInbox = Inbox<retherm::shot_result_t>;
    using StatusInbox = Inbox<retherm::engine_status_t>;
    SubscribeRaw<TelemetryInbox, &TelemetryInbox::OnRaw>(*lcm_, kEngineTelemetryChannel, &telemetry_);
    SubscribeRaw<ResultInbox, &ResultInbox::OnRaw>(*lcm_, kShotResultChannel, &results_);
    SubscribeRaw<StatusInbox, &StatusInbox::OnRaw>(*lcm_, kEngineStatusChannel, &status_);
    source_.tap = &tap_;
    source_.source_id = kSourceId;
  }

  /// A finished shot of `rows` rows: its rows queued as the control loop
  /// queues them, then its result in the outbox.
  void FinishShot(std::int64_t shot_id, int rows) {
    engine::ShotRecord r;
    r.request.shot_id = shot_id;
    r.ended = true;
    for (int i = 0; i < rows; ++i) {
      engine::TracePoint p;
      p.t_ms = static_cast<float>(i - 3);
      p.temperature_c = 20.0f + 0.25f * static_cast<float>(i);
      p.reference_c = 21.0f;
      p.power_mw = static_cast<float>(i);
      p.state = i < 3 ? engine::EngineState::kCalibrating : engine::EngineState::kControlling;
      r.trace.push_back(p);
    }
    tap_.Begin(shot_id);
    tap_.Follow(r, engine::EngineState::kDone);
    Outgoing* o = outbox_->BeginPush();
    ASSERT_NE(o, nullptr);
    o->kind = Outgoing::kResult;
    o->record = r;
    outbox_->CommitPush();
  }

  void PushStatus() {
    Outgoing* o = outbox_->BeginPush();
    ASSERT_NE(o, nullptr);
    o->kind = Outgoing::kStatus;
    outbox_->CommitPush();
  }

  void Dispatch() {
    while (lcm_->handleTimeout(0) > 0) {
    }
  }

  std::unique_ptr<Outbox> outbox_;
  std::unique_ptr<TelemetryQueue> queue_;
  TelemetryTap tap_{queue_.get()};
  TelemetrySource source_;
  std::unique_ptr<lcm::LCM> lcm_;
  std::string order_;  // one letter per message as it arrived: T telemetry, R result, S status
  Inbox<retherm::engine_telemetry_t> telemetry_{'T', &order_, {}};
  Inbox<retherm::shot_result_t> results_{'R', &order_, {}};
  Inbox<retherm::engine_status_t> status_{'S', &order_, {}};
};

TEST_F(EnginePublisherTest, AShotsTelemetryIsPublishedBeforeItsResult) {
  PushStatus();
  FinishShot(5, 40);
  EXPECT_EQ(DrainOutbox(outbox_.get(), lcm_.get(), nullptr, &source_), 2);
  Dispatch();
  EXPECT_EQ(order_, "STR");  // the status does not wait; the rows come before the result
  ASSERT_EQ(telemetry_.messages.size(), 1u);
  const retherm::engine_telemetry_t& m = telemetry_.messages[0];
  EXPECT_EQ(m.shot_id, 5);
  EXPECT_EQ(m.source_id, kSourceId);
  EXPECT_EQ(m.first_index, 0);
  EXPECT_EQ(m.n, 40);
  EXPECT_GT(m.utime, 0);
  ASSERT_EQ(results_.messages.size(), 1u);
  ASSERT_EQ(results_.messages[0].n, 40);
  for (int i = 0; i < 40; ++i) {
    EXPECT_EQ(m.t_ms[i], results_.messages[0].t_ms[i]);
    EXPECT_EQ(m.temperature_c[i], results_.messages[0].temperature_c[i]);
    EXPECT_EQ(m.power_mw[i], results_.messages[0].power_mw[i]);
    EXPECT_EQ(m.state[i], results_.messages[0].state[i]);
  }
}

TEST_F(EnginePublisherTest, LongTracesGoInSeveralBatchesOfConsecutiveRows) {
  FinishShot(6, TelemetryTap::kMaxBatchRows + 20);
  EXPECT_EQ(PublishTelemetry(source_, lcm_.get(), 1234), 2);
  Dispatch();
  ASSERT_EQ(telemetry_.messages.size(), 2u);
  EXPECT_EQ(telemetry_.messages[0].n, TelemetryTap::kMaxBatchRows);
  EXPECT_EQ(telemetry_.messages[1].first_index, TelemetryTap::kMaxBatchRows);
  EXPECT_EQ(telemetry_.messages[1].n, 20);
  EXPECT_EQ(telemetry_.messages[1].utime, 1234);
  EXPECT_EQ(PublishTelemetry(source_, lcm_.get(), 1235), 0);  // nothing left
}

TEST_F(EnginePublisherTest, WithoutATapNoTelemetryIsPublished) {
  FinishShot(7, 10);
  const TelemetrySource none;
  EXPECT_EQ(DrainOutbox(outbox_.get(), lcm_.get(), nullptr, &none), 1);
  EXPECT_EQ(DrainOutbox(outbox_.get(), lcm_.get(), nullptr), 0);
  Dispatch();
  EXPECT_EQ(order_, "R");
}

TEST_F(EnginePublisherTest, ThePublisherLoopSendsEverythingQueuedBeforeTheStop) {
  source_.period_ns = 3'600'000'000'000;  // an hour: only the first round and the result flush the telemetry
  FinishShot(8, 30);
  PushStatus();
  std::atomic<bool> stop{true};
  RunPublisher(outbox_.get(), lcm_.get(), &stop, source_);
  Dispatch();
  EXPECT_EQ(order_, "TRS");
  EXPECT_EQ(telemetry_.messages.at(0).n, 30);
}

}  // namespace
}  // namespace retherm::apps
