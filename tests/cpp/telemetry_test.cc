// Tests of the engine's live telemetry (cpp/apps/telemetry.h): the rows a
// TelemetryTap queues while the core engine treats a shot on a simulated
// site are the shot record's trace, value for value (the calibration's rows
// with their final time); batches hold consecutive rows of one shot; a full
// queue drops rows and counts them, and the rows after the gap still come.

#include "telemetry.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <memory>
#include <vector>

#include "retherm/engine/engine.h"
#include "retherm/engine/engine_config.h"
#include "retherm/oa/grueneisen.h"
#include "retherm/plant/thermal_site.h"

namespace retherm::apps {
namespace {

using engine::EngineState;

/// A site heated by the engine's commands, three OA pulses per 1 ms step
/// (the paper's timing, as engine_test.cc's bench); Follow() after each step.
class TapBench {
 public:
  TapBench() : engine_(engine::EngineConfig::Paper()), site_(Site()), model_(engine_.config().calibration.grueneisen) {}

  static plant::ThermalSiteParams Site() {
    plant::ThermalSiteParams p;
    p.tau_ms = 20.0;
    p.kappa_c_per_mw = 0.553;
    p.start_temperature_c = 20.0;
    return p;
  }

  bool Start(std::int64_t shot_id, double duration_ms) {
    engine::ShotRequest r;
    r.shot_id = shot_id;
    r.aim_c = 40.0;
    r.duration_ms = duration_ms;
    if (!engine_.StartShot(r, now_us_)) return false;
    tap.Begin(shot_id);
    return true;
  }

  engine::StepOutput Step() {
    for (int m = 1; m <= 3; ++m) {
      site_.Advance(power_mw_, 1e-3 / 3);
      oa::OaSample s;
      s.seq = pulse_++;
      s.pulse_energy_uj = 1.0;
      s.amplitude = 1000.0 * model_.Gamma(site_.temperature_c());
      s.receipt_us = now_us_ + m * 333;
      engine_.PushOaSample(s);
    }
    now_us_ += 1000;
    const engine::StepOutput out = engine_.Step(now_us_);
    power_mw_ = out.power_mw;
    tap.Follow(engine_.record(), engine_.state());
    return out;
  }

  void RunToEnd() {
    for (int i = 0; i < 2000; ++i) {
      if (Step().shot_ended) return;
    }
    FAIL() << "the shot did not end";
  }

  /// Every queued row, in order (through Take(), as the publisher reads them).
  std::vector<retherm::engine_telemetry_t> TakeAll(std::int32_t max_rows = TelemetryTap::kMaxBatchRows) {
    std::vector<retherm::engine_telemetry_t> batches;
    retherm::engine_telemetry_t m{};
    while (tap.Take(&m, max_rows) > 0) batches.push_back(m);
    return batches;
  }

  const engine::Engine& engine() const { return engine_; }

  std::unique_ptr<TelemetryQueue> queue = std::make_unique<TelemetryQueue>();
  TelemetryTap tap{queue.get()};

 private:
  engine::Engine engine_;
  plant::ThermalSite site_;
  oa::GrueneisenModel model_;
  double power_mw_ = 0.0;
  std::int64_t now_us_ = 0;
  std::int64_t pulse_ = 0;
};

/// The rows of `batches` concatenated, checking that they are consecutive rows of `shot_id` from row 0.
std::vector<engine::TracePoint> Rows(const std::vector<retherm::engine_telemetry_t>& batches, std::int64_t shot_id) {
  std::vector<engine::TracePoint> rows;
  for (const retherm::engine_telemetry_t& m : batches) {
    EXPECT_EQ(m.shot_id, shot_id);
    EXPECT_EQ(m.first_index, static_cast<std::int32_t>(rows.size()));
    EXPECT_EQ(m.n, static_cast<std::int32_t>(m.t_ms.size()));
    for (std::int32_t i = 0; i < m.n; ++i) {
      engine::TracePoint p;
      p.t_ms = m.t_ms[i];
      p.temperature_c = m.temperature_c[i];
      p.reference_c = m.reference_c[i];
      p.power_mw = m.power_mw[i];
      p.state = static_cast<EngineState>(m.state[i]);
      p.dose = m.omega[i];
      rows.push_back(p);
    }
  }
  return rows;
}

/// Bit for bit (NaN equals NaN: the calibration rows' temperature is NaN).
void ExpectSameRows(const std::vector<engine::TracePoint>& got, const std::vector<engine::TracePoint>& want) {
  ASSERT_EQ(got.size(), want.size());
  auto same = [](float a, float b) { return (std::isnan(a) && std::isnan(b)) || a == b; };
  for (std::size_t i = 0; i < want.size(); ++i) {
    EXPECT_TRUE(same(got[i].t_ms, want[i].t_ms)) << "row " << i << ": t " << got[i].t_ms << " vs " << want[i].t_ms;
    EXPECT_TRUE(same(got[i].temperature_c, want[i].temperature_c)) << "row " << i;
    EXPECT_TRUE(same(got[i].reference_c, want[i].reference_c)) << "row " << i;
    EXPECT_TRUE(same(got[i].power_mw, want[i].power_mw)) << "row " << i;
    EXPECT_EQ(got[i].state, want[i].state) << "row " << i;
    EXPECT_TRUE(same(got[i].dose, want[i].dose)) << "row " << i;
  }
}

TEST(TelemetryTapTest, TheRowsOfAShotAreItsTraceValueForValue) {
  TapBench b;
  ASSERT_TRUE(b.Start(7, 60.0));
  b.RunToEnd();
  const engine::ShotRecord& r = b.engine().record();
  ASSERT_EQ(b.engine().state(), EngineState::kDone);
  ASSERT_GT(r.trace.size(), 60u);
  const std::vector<retherm::engine_telemetry_t> batches = b.TakeAll();
  ExpectSameRows(Rows(batches, 7), r.trace);
  EXPECT_EQ(batches.back().dropped, 0);
  // The calibration's rows carry their final, negative time; the loop starts at 0.
  EXPECT_LT(batches.front().t_ms.front(), 0.0f);
  EXPECT_EQ(batches.front().state.front(), static_cast<std::int8_t>(EngineState::kCalibrating));
}

TEST(TelemetryTapTest, CalibrationRowsWaitForTheLoopStartThenEachStepQueuesItsRow) {
  TapBench b;
  ASSERT_TRUE(b.Start(8, 50.0));
  (void)b.Step();  // calibrating (3 of the 9 calibration samples)
  EXPECT_EQ(b.engine().state(), EngineState::kCalibrating);
  EXPECT_TRUE(b.TakeAll().empty()) << "a calibration row's time is provisional until the loop starts";
  while (b.engine().state() == EngineState::kCalibrating) (void)b.Step();
  const std::size_t rows = b.engine().record().trace.size();
  std::vector<retherm::engine_telemetry_t> batches = b.TakeAll();
  ASSERT_EQ(batches.size(), 1u);
  EXPECT_EQ(batches[0].n, static_cast<std::int32_t>(rows));
  (void)b.Step();  // controlling: one row per step
  batches = b.TakeAll();
  ASSERT_EQ(batches.size(), 1u);
  EXPECT_EQ(batches[0].first_index, static_cast<std::int32_t>(rows));
  EXPECT_EQ(batches[0].n, 1);
  EXPECT_EQ(batches[0].state[0], static_cast<std::int8_t>(EngineState::kControlling));
}

TEST(TelemetryTapTest, BatchesAreCappedAndNeverMixTwoShots) {
  TapBench b;
  ASSERT_TRUE(b.Start(1, 20.0));
  b.RunToEnd();
  const std::vector<engine::TracePoint> first = b.engine().record().trace;
  ASSERT_TRUE(b.Start(2, 20.0));  // a finished shot (DONE) may be followed at once
  b.RunToEnd();
  const std::vector<engine::TracePoint> second = b.engine().record().trace;
  std::vector<retherm::engine_telemetry_t> batches = b.TakeAll(/*max_rows=*/7);
  std::vector<retherm::engine_telemetry_t> of1, of2;
  for (const retherm::engine_telemetry_t& m : batches) {
    EXPECT_LE(m.n, 7);
    (m.shot_id == 1 ? of1 : of2).push_back(m);
  }
  ExpectSameRows(Rows(of1, 1), first);
  ExpectSameRows(Rows(of2, 2), second);
  ASSERT_FALSE(of1.empty());
  EXPECT_EQ(of1.back().shot_id, 1);  // the batches of shot 1 all come before those of shot 2
  EXPECT_EQ(batches[of1.size()].shot_id, 2);
}

TEST(TelemetryTapTest, AFullQueueDropsRowsCountsThemAndTheStepGoesOn) {
  TapBench b;
  // Nobody takes: two long shots nearly fill the queue, a third overflows it.
  std::size_t recorded = 0;
  for (std::int64_t id : {10, 11}) {
    ASSERT_TRUE(b.Start(id, 1000.0));
    b.RunToEnd();
    recorded += b.engine().record().trace.size();
    for (int i = 0; i < 300; ++i) (void)b.Step();  // the site cools (15 tau) before the next shot
  }
  ASSERT_LT(recorded, TelemetryQueue::kCapacity);
  ASSERT_TRUE(b.Start(12, 1000.0));
  while (b.tap.dropped() == 0) ASSERT_FALSE(b.Step().shot_ended) << "the queue never filled";
  for (int i = 0; i < 10; ++i) (void)b.Step();  // every step goes on; its row is dropped
  const std::size_t rows12 = b.engine().record().trace.size();
  EXPECT_EQ(b.tap.dropped(), static_cast<std::int64_t>(recorded + rows12 - TelemetryQueue::kCapacity));
  std::vector<retherm::engine_telemetry_t> batches = b.TakeAll();
  std::size_t taken = 0;
  for (const retherm::engine_telemetry_t& m : batches) taken += static_cast<std::size_t>(m.n);
  EXPECT_EQ(taken, TelemetryQueue::kCapacity);
  EXPECT_EQ(batches.back().dropped, b.tap.dropped());
  // Room again: the next row comes, after a gap in first_index.
  ASSERT_EQ(b.Step().state, EngineState::kControlling);
  batches = b.TakeAll();
  ASSERT_EQ(batches.size(), 1u);
  EXPECT_EQ(batches[0].shot_id, 12);
  EXPECT_EQ(batches[0].first_index, static_cast<std::int32_t>(rows12));
  EXPECT_EQ(batches[0].n, 1);
}

TEST(TelemetryTapTest, NothingIsQueuedBeforeAShotOrAfterItsRowsWereSent) {
  TapBench b;
  for (int i = 0; i < 5; ++i) (void)b.Step();  // idle: no shot followed
  EXPECT_TRUE(b.TakeAll().empty());
  ASSERT_TRUE(b.Start(4, 10.0));
  b.RunToEnd();
  EXPECT_FALSE(b.TakeAll().empty());
  for (int i = 0; i < 5; ++i) (void)b.Step();  // DONE: no new rows
  EXPECT_TRUE(b.TakeAll().empty());
}

}  // namespace
}  // namespace retherm::apps
