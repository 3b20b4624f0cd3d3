// Tests of the translation between the LCM messages and the core's types
// (cpp/apps/lcm_translate.h): every field lands where it belongs, a rejected
// request carries NaN metrics and no trace, a truncated trace says so, and
// a message survives its own encoding (what the publisher sends is what a
// client decodes).

#include "lcm_translate.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <vector>

#include "lcm_decode.h"

namespace retherm::apps {
namespace {

using ::testing::HasSubstr;

// `m` encoded, then decoded as the apps decode what they receive (lcm_decode.h).
template <typename Message>
Message RoundTrip(const Message& m) {
  std::vector<std::uint8_t> buf(static_cast<std::size_t>(m.getEncodedSize()));
  EXPECT_EQ(m.encode(buf.data(), 0, static_cast<int>(buf.size())), static_cast<int>(buf.size()));
  const lcm::ReceiveBuffer rb{buf.data(), static_cast<std::uint32_t>(buf.size()), 0};
  Message back{};
  EXPECT_TRUE(Decode(&rb, &back));
  return back;
}

engine::ShotRecord FinishedRecord() {
  engine::ShotRecord r;
  r.request.shot_id = 17;
  r.request.aim_c = 43.5;
  r.metrics.t_rise_ms = 12.25;
  r.metrics.overshoot_pct = 1.5;
  r.metrics.t_ratio_pct = 99.75;
  r.metrics.peak_temperature_c = 44.0;
  r.metrics.peak_power_mw = 88.5;
  r.metrics.energy_mj = 4.125;
  r.controller_used = engine::ControllerUsed::kModelBasedThenPid;
  std::snprintf(r.controller_reason.data(), r.controller_reason.size(), "%s", "fell back at 30 ms");
  r.fallback_ms = 30.0;
  r.estimated_tau_ms = 21.5;
  r.estimated_kappa_c_per_mw = 0.84;
  for (int k = 0; k < 3; ++k) {
    engine::TracePoint p;
    p.t_ms = static_cast<float>(k);
    p.temperature_c = 20.0f + static_cast<float>(k);
    p.reference_c = 40.0f;
    p.power_mw = 10.0f * static_cast<float>(k);
    p.state = engine::EngineState::kControlling;
    p.dose = 0.25f * static_cast<float>(k);
    r.trace.push_back(p);
  }
  return r;
}

TEST(LcmTranslateTest, SinceUsStampNs) {
  EXPECT_EQ(SinceUsStampNs(5'000'000, 4'000), 1'000'000);
  EXPECT_EQ(SinceUsStampNs(0, 1), -1000);
  // A stamp that would overflow when scaled to ns is not on this clock.
  EXPECT_EQ(SinceUsStampNs(0, std::numeric_limits<std::int64_t>::max()), std::numeric_limits<std::int64_t>::max());
  EXPECT_EQ(SinceUsStampNs(0, std::numeric_limits<std::int64_t>::min()), std::numeric_limits<std::int64_t>::max());
}

TEST(LcmTranslateTest, OaSampleKeepsTheProbeStampAndTheReceipt) {
  retherm::oa_sample_t m{};
  m.utime = 1'000'123;
  m.seq = 42;
  m.amplitude = 512.5;
  m.pulse_energy_uj = 0.98;
  const ReceivedSample r = ToReceivedSample(m, 2'000'456'789);
  EXPECT_EQ(r.probe_us, 1'000'123);
  EXPECT_EQ(r.receipt_ns, 2'000'456'789);
  EXPECT_EQ(r.sample.receipt_us, 2'000'456);
  EXPECT_EQ(r.sample.seq, 42);
  EXPECT_EQ(r.sample.amplitude, 512.5);
  EXPECT_EQ(r.sample.pulse_energy_uj, 0.98);
}

TEST(LcmTranslateTest, ShotRequestFieldByField) {
  retherm::shot_request_t m{};
  m.shot_id = 9;
  m.aim_c = 41.0;
  m.duration_ms = 250.0;
  m.max_irradiation_ms = 300.0;
  m.start_temperature_c = 22.5;
  const engine::ShotRequest r = ToShotRequest(m);
  EXPECT_EQ(r.shot_id, 9);
  EXPECT_EQ(r.aim_c, 41.0);
  EXPECT_EQ(r.duration_ms, 250.0);
  EXPECT_EQ(r.max_irradiation_ms, 300.0);
  EXPECT_EQ(r.start_temperature_c, 22.5);
}

TEST(LcmTranslateTest, OperatorCommands) {
  retherm::engine_command_t m{};
  m.command = retherm::engine_command_t::COMMAND_ABORT;
  ASSERT_TRUE(ToCommand(m).has_value());
  EXPECT_EQ(ToCommand(m)->kind, Command::kAbort);
  m.command = retherm::engine_command_t::COMMAND_RESET;
  ASSERT_TRUE(ToCommand(m).has_value());
  EXPECT_EQ(ToCommand(m)->kind, Command::kReset);
  for (const std::int8_t unknown : {0, 3, -1, 127}) {
    m.command = unknown;
    EXPECT_FALSE(ToCommand(m).has_value()) << "command " << int{unknown};
  }
}

TEST(LcmTranslateTest, FinishedShotResult) {
  const engine::ShotRecord r = FinishedRecord();
  retherm::loop_timing_t timing{};
  timing.steps_on_sample = 250;
  timing.sample_age_p99_us = 310.0;
  const retherm::shot_result_t m = RoundTrip(ToShotResult(r, timing, 123456));
  EXPECT_EQ(m.utime, 123456);
  EXPECT_EQ(m.shot_id, 17);
  EXPECT_EQ(m.outcome, +retherm::shot_result_t::OUTCOME_DONE);
  EXPECT_EQ(m.aim_c, 43.5);
  EXPECT_EQ(m.t_rise_ms, 12.25);
  EXPECT_EQ(m.overshoot_pct, 1.5);
  EXPECT_EQ(m.t_ratio_pct, 99.75);
  EXPECT_EQ(m.peak_temperature_c, 44.0);
  EXPECT_EQ(m.peak_power_mw, 88.5);
  EXPECT_EQ(m.energy_mj, 4.125);
  EXPECT_EQ(m.fault, 0);
  EXPECT_EQ(m.reason, "");
  EXPECT_EQ(m.controller_used, +retherm::shot_result_t::CONTROLLER_MODEL_BASED_THEN_PID);
  EXPECT_EQ(m.controller_reason, "fell back at 30 ms");
  EXPECT_EQ(m.fallback_ms, 30.0);
  EXPECT_EQ(m.estimated_tau_ms, 21.5);
  EXPECT_EQ(m.estimated_kappa_c_per_mw, 0.84);
  EXPECT_EQ(m.timing.steps_on_sample, 250);
  EXPECT_EQ(m.timing.sample_age_p99_us, 310.0);
  ASSERT_EQ(m.n, 3);
  EXPECT_EQ(m.t_ms, std::vector<float>({0.0f, 1.0f, 2.0f}));
  EXPECT_EQ(m.temperature_c, std::vector<float>({20.0f, 21.0f, 22.0f}));
  EXPECT_EQ(m.reference_c, std::vector<float>({40.0f, 40.0f, 40.0f}));
  EXPECT_EQ(m.power_mw, std::vector<float>({0.0f, 10.0f, 20.0f}));
  EXPECT_EQ(m.state, std::vector<std::int8_t>(3, +retherm::aom_command_t::STATE_CONTROLLING));
  EXPECT_EQ(m.omega, std::vector<float>({0.0f, 0.25f, 0.5f}));
}

TEST(LcmTranslateTest, FaultedShotWithATruncatedTraceSaysBoth) {
  engine::ShotRecord r = FinishedRecord();
  r.fault = engine::Fault::kOverTemperature;
  std::snprintf(r.reason.data(), r.reason.size(), "%s", "70.2 degC > 70 degC");
  r.trace_truncated = true;
  const retherm::shot_result_t m = ToShotResult(r, retherm::loop_timing_t{}, 1);
  EXPECT_EQ(m.outcome, +retherm::shot_result_t::OUTCOME_FAULT);
  EXPECT_EQ(m.fault, +retherm::engine_status_t::FAULT_OVER_TEMPERATURE);
  EXPECT_EQ(m.reason, "70.2 degC > 70 degC; trace truncated");
  // Without a fault reason the note stands alone.
  r.reason[0] = '\0';
  EXPECT_EQ(ToShotResult(r, retherm::loop_timing_t{}, 1).reason, "trace truncated");
}

TEST(LcmTranslateTest, RejectionHasNanMetricsAndNoTrace) {
  const retherm::shot_result_t m = RoundTrip(ToRejection(5, 39.0, "shot_request.aim_c = 90 is invalid", 77));
  EXPECT_EQ(m.utime, 77);
  EXPECT_EQ(m.shot_id, 5);
  EXPECT_EQ(m.outcome, +retherm::shot_result_t::OUTCOME_REJECTED);
  EXPECT_EQ(m.aim_c, 39.0);
  EXPECT_THAT(m.reason, HasSubstr("aim_c = 90"));
  EXPECT_TRUE(std::isnan(m.t_rise_ms));
  EXPECT_TRUE(std::isnan(m.overshoot_pct));
  EXPECT_TRUE(std::isnan(m.t_ratio_pct));
  EXPECT_TRUE(std::isnan(m.peak_temperature_c));
  EXPECT_TRUE(std::isnan(m.fallback_ms));
  EXPECT_TRUE(std::isnan(m.estimated_tau_ms));
  EXPECT_TRUE(std::isnan(m.estimated_kappa_c_per_mw));
  EXPECT_EQ(m.peak_power_mw, 0.0);
  EXPECT_EQ(m.energy_mj, 0.0);
  EXPECT_EQ(m.fault, 0);
  EXPECT_EQ(m.n, 0);
  EXPECT_TRUE(m.t_ms.empty());
}

TEST(LcmTranslateTest, OutboxItemsChooseTheirTranslation) {
  Outgoing o;
  o.kind = Outgoing::kRejected;
  o.shot_id = 3;
  o.aim_c = 40.0;
  o.utime = 9;
  CopyReason(o.reason, sizeof o.reason, "engine busy");
  o.record = FinishedRecord();  // ignored for a rejection
  EXPECT_EQ(ToShotResult(o).outcome, +retherm::shot_result_t::OUTCOME_REJECTED);
  EXPECT_EQ(ToShotResult(o).shot_id, 3);
  EXPECT_EQ(ToShotResult(o).reason, "engine busy");
  o.kind = Outgoing::kResult;
  EXPECT_EQ(ToShotResult(o).outcome, +retherm::shot_result_t::OUTCOME_DONE);
  EXPECT_EQ(ToShotResult(o).shot_id, 17);
  EXPECT_EQ(ToShotResult(o).n, 3);
}

TEST(LcmTranslateTest, CopyReasonTruncatesAndTerminates) {
  char small[6];
  CopyReason(small, sizeof small, "abcdefgh");
  EXPECT_STREQ(small, "abcde");
  CopyReason(small, sizeof small, "ab");
  EXPECT_STREQ(small, "ab");
}

TEST(LcmTranslateTest, EngineStatusFieldByField) {
  StatusSnapshot s;
  s.utime = 11;
  s.state = engine::EngineState::kFault;
  s.shot_id = 12;
  s.fault = engine::Fault::kOaTimeout;
  CopyReason(s.fault_reason, sizeof s.fault_reason, "no OA sample for 2.1 ms");
  s.cycles = 13;
  s.p50_us = 14.0;
  s.p99_us = 15.0;
  s.max_us = 16.0;
  s.overruns = 17;
  s.oa_samples = 18;
  s.oa_lost = 19;
  s.oa_duplicates = 20;
  s.oa_rejected = 21;
  s.foreign_commands = 22;
  s.undecodable = 23;
  s.source_id = 24;
  s.realtime = true;
  s.timing.steps_on_clock = 25;
  const retherm::engine_status_t m = RoundTrip(ToEngineStatus(s));
  EXPECT_EQ(m.utime, 11);
  EXPECT_EQ(m.state, +retherm::aom_command_t::STATE_FAULT);
  EXPECT_EQ(m.shot_id, 12);
  EXPECT_EQ(m.fault, +retherm::engine_status_t::FAULT_OA_TIMEOUT);
  EXPECT_EQ(m.fault_reason, "no OA sample for 2.1 ms");
  EXPECT_EQ(m.cycles, 13);
  EXPECT_EQ(m.latency_p50_us, 14.0);
  EXPECT_EQ(m.latency_p99_us, 15.0);
  EXPECT_EQ(m.latency_max_us, 16.0);
  EXPECT_EQ(m.overruns, 17);
  EXPECT_EQ(m.oa_samples, 18);
  EXPECT_EQ(m.oa_lost, 19);
  EXPECT_EQ(m.oa_duplicates, 20);
  EXPECT_EQ(m.oa_rejected, 21);
  EXPECT_EQ(m.foreign_commands, 22);
  EXPECT_EQ(m.undecodable, 23);
  EXPECT_EQ(m.source_id, 24);
  EXPECT_TRUE(m.realtime);
  EXPECT_EQ(m.timing.steps_on_clock, 25);
}

TEST(LcmTranslateTest, AomCommandKeepsItsSource) {
  retherm::aom_command_t m{};
  m.source_id = 777;
  SetAomCommand(5, 6, 50.0, 0.6, engine::EngineState::kControlling, 1234, 1500.4, &m);
  const retherm::aom_command_t back = RoundTrip(m);
  EXPECT_EQ(back.seq, 5);
  EXPECT_EQ(back.shot_id, 6);
  EXPECT_EQ(back.power_mw, 50.0);
  EXPECT_EQ(back.drive_level, 0.6);
  EXPECT_EQ(back.state, +retherm::aom_command_t::STATE_CONTROLLING);
  EXPECT_EQ(back.utime, 1234);
  EXPECT_EQ(back.source_id, 777);
  EXPECT_EQ(back.valid_for_us, 1500);  // the lease in whole us

  const AomEvent e = ToAomEvent(back, 99);
  EXPECT_EQ(e.valid_for_us, 1500);
  EXPECT_EQ(e.t_us, 99);  // the receipt, not the sender's stamp
  EXPECT_EQ(e.drive_level, 0.6);
  EXPECT_EQ(e.source_id, 777);
  EXPECT_EQ(e.state, +retherm::aom_command_t::STATE_CONTROLLING);
}

}  // namespace
}  // namespace retherm::apps
