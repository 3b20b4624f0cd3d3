// Tests of the engine's control thread (cpp/apps/engine_loop.h) on the real
// clock, for a few tens of milliseconds, with its AOM commands sent over
// LCM's in-process queue (memq://): one command per step with the laser off
// while no shot runs, status at its rate, operator commands taken in the
// step, a probe that stays silent faulting the shot between steps, and a
// shot still running at the stop ended with its result. The checks hold
// whatever a host stall does to the timing.

#include "engine_loop.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "channels.h"
#include "lcm_decode.h"
#include "lcm_url.h"

namespace retherm::apps {
namespace {

using ::testing::HasSubstr;

constexpr std::int64_t kSourceId = 4321;

/// The AOM commands sent, decoded as the apps decode (subscribed through
/// SubscribeRaw: UBSan reports LCM's typed C++ trampoline as a member call on
/// a null object).
struct AomInbox {
  void OnRaw(const lcm::ReceiveBuffer* rbuf) {
    retherm::aom_command_t m{};
    EXPECT_TRUE(Decode(rbuf, &m));
    commands.push_back(m);
  }
  std::vector<retherm::aom_command_t> commands;
};

class EngineLoopTest : public ::testing::Test {
 protected:
  EngineLoopTest()
      : eng_(engine::EngineConfig::Paper()),
        oa_(std::make_unique<OaQueue>()),
        commands_(std::make_unique<CommandQueue>()),
        outbox_(std::make_unique<Outbox>()) {
    EXPECT_EQ(CheckLcmUrl("memq://", /*allow_memq=*/true), "");
    lcm_ = std::make_unique<lcm::LCM>("memq://");
    tx_ = std::make_unique<lcm::LCM>("memq://");
    SubscribeRaw<AomInbox, &AomInbox::OnRaw>(*tx_, kAomCommandChannel, &aom_);
    rx_ = std::make_unique<EngineReceiver>(lcm_.get(), &eng_.config(), oa_.get(), &bell_, commands_.get());
    rx_->source_id = kSourceId;
    const std::size_t capacity = eng_.record().trace.capacity();
    outbox_->InitSlots([&](Outgoing& o) { o.record.trace.reserve(capacity); });
  }

  /// Runs the loop on a free-running clock for `run_ms` (0: one step), then Finish().
  void RunFor(double run_ms, TelemetryTap* telemetry = nullptr) {
    ControlLoopOptions o;
    o.start_ns = MonotonicNs();
    o.stop_ns = o.start_ns + static_cast<std::int64_t>(run_ms * 1e6);
    o.follow_probe = false;
    o.status_hz = 100.0;  // every 10 steps
    o.source_id = kSourceId;
    loop_ = std::make_unique<ControlLoop>(&eng_, rx_.get(), oa_.get(), commands_.get(), outbox_.get(), &bell_,
                                          tx_.get(), o, telemetry);
    std::atomic<bool> stop{false};
    loop_->Run(&stop);
    EXPECT_TRUE(stop.load());
    loop_->Finish();
    while (tx_->handleTimeout(0) > 0) {
    }
    while (const Outgoing* item = outbox_->Front()) {
      out_.push_back(*item);
      outbox_->PopFront();
    }
  }

  void PushShot(std::int64_t shot_id) {
    Command c;
    c.kind = Command::kShot;
    c.request.shot_id = shot_id;
    c.request.aim_c = 40.0;
    c.request.duration_ms = 100.0;
    ASSERT_TRUE(commands_->Push(c));
  }

  std::vector<const Outgoing*> Items(Outgoing::Kind kind) const {
    std::vector<const Outgoing*> v;
    for (const Outgoing& o : out_) {
      if (o.kind == kind) v.push_back(&o);
    }
    return v;
  }

  engine::Engine eng_;
  std::unique_ptr<OaQueue> oa_;
  std::unique_ptr<CommandQueue> commands_;
  std::unique_ptr<Outbox> outbox_;
  Doorbell bell_;
  std::unique_ptr<lcm::LCM> lcm_, tx_;
  std::unique_ptr<EngineReceiver> rx_;
  std::unique_ptr<ControlLoop> loop_;
  AomInbox aom_;
  std::vector<Outgoing> out_;
};

TEST_F(EngineLoopTest, IdleStepsCommandTheLaserOffAndReportStatus) {
  RunFor(30.0);
  // One command per step and a last one from Finish(), numbered without gaps, all off.
  ASSERT_GE(aom_.commands.size(), 2u);
  for (std::size_t i = 0; i < aom_.commands.size(); ++i) {
    const retherm::aom_command_t& c = aom_.commands[i];
    EXPECT_EQ(c.seq, static_cast<std::int64_t>(i));
    EXPECT_EQ(c.source_id, kSourceId);
    EXPECT_EQ(c.power_mw, 0.0);
    EXPECT_EQ(c.drive_level, 0.0);
    EXPECT_EQ(c.state, +retherm::aom_command_t::STATE_IDLE);
    EXPECT_EQ(c.shot_id, 0);
  }
  // Status at the first step and every 10th, and a last one from Finish().
  const std::vector<const Outgoing*> status = Items(Outgoing::kStatus);
  ASSERT_GE(status.size(), 2u);
  EXPECT_LE(status.size(), aom_.commands.size() / 10 + 2);
  EXPECT_EQ(status.back()->status.state, engine::EngineState::kIdle);
  EXPECT_EQ(status.back()->status.source_id, kSourceId);
  EXPECT_TRUE(Items(Outgoing::kResult).empty());
}

TEST_F(EngineLoopTest, TwoRequestsInOneStepTheFirstWinsTheSecondIsRejected) {
  PushShot(1);
  PushShot(2);
  RunFor(0.0);
  const std::vector<const Outgoing*> rejected = Items(Outgoing::kRejected);
  ASSERT_EQ(rejected.size(), 1u);
  EXPECT_EQ(rejected[0]->shot_id, 2);
  EXPECT_THAT(rejected[0]->reason, HasSubstr("engine busy or faulted"));
}

TEST_F(EngineLoopTest, AShotRunningAtTheStopEndsWithItsResult) {
  PushShot(5);
  RunFor(0.0);  // the shot starts after the first step; the loop stops there
  const std::vector<const Outgoing*> results = Items(Outgoing::kResult);
  ASSERT_EQ(results.size(), 1u);
  EXPECT_EQ(results[0]->record.request.shot_id, 5);
  EXPECT_NE(results[0]->record.fault, engine::Fault::kNone);
  EXPECT_THAT(results[0]->record.reason.data(), HasSubstr("engine stopped during the shot"));
  EXPECT_EQ(Items(Outgoing::kStatus).back()->status.state, engine::EngineState::kFault);
  for (const retherm::aom_command_t& c : aom_.commands) EXPECT_EQ(c.power_mw, 0.0);
}

TEST_F(EngineLoopTest, ASilentProbeFaultsTheShotAndTheLaserStaysOff) {
  PushShot(6);
  RunFor(40.0);  // no OA sample ever arrives: the OA timeout (2 ms) ends the calibration
  const std::vector<const Outgoing*> results = Items(Outgoing::kResult);
  ASSERT_EQ(results.size(), 1u);
  EXPECT_EQ(results[0]->record.request.shot_id, 6);
  EXPECT_NE(results[0]->record.fault, engine::Fault::kNone);
  for (const retherm::aom_command_t& c : aom_.commands) EXPECT_EQ(c.power_mw, 0.0);
  EXPECT_EQ(eng_.state(), engine::EngineState::kFault);
}

TEST_F(EngineLoopTest, TheTelemetryOfAShotIsItsResultsTraceQueuedBeforeTheResult) {
  auto queue = std::make_unique<TelemetryQueue>();
  TelemetryTap tap(queue.get());
  PushShot(9);
  RunFor(40.0, &tap);  // calibrating on a silent probe until the OA timeout faults the shot
  const std::vector<const Outgoing*> results = Items(Outgoing::kResult);
  ASSERT_EQ(results.size(), 1u);
  const std::vector<engine::TracePoint>& trace = results[0]->record.trace;
  // 1-3 rows: the steps before the 2 ms timeout, fewer when the host delays this thread (seen in CI: 1).
  ASSERT_GE(trace.size(), 1u);
  retherm::engine_telemetry_t m{};
  ASSERT_EQ(tap.Take(&m), static_cast<std::int32_t>(trace.size()));
  EXPECT_EQ(m.shot_id, 9);
  EXPECT_EQ(m.first_index, 0);
  for (std::size_t i = 0; i < trace.size(); ++i) {
    EXPECT_EQ(m.t_ms[i], trace[i].t_ms) << "the calibration rows leave with their final time";
    EXPECT_EQ(m.power_mw[i], 0.0f);
    EXPECT_EQ(m.state[i], static_cast<std::int8_t>(trace[i].state));
  }
  EXPECT_EQ(tap.Take(&m), 0);
  EXPECT_EQ(tap.dropped(), 0);
}

}  // namespace
}  // namespace retherm::apps
