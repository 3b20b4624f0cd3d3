// Tests of the simulated plant's probe period (cpp/apps/plant_cycle.h) and
// of its AOM command receiver (cpp/apps/aom_receiver.h): commands drive the
// laser through the source arbiter, each pulse is numbered and stamped, and
// the test options (--drop-every, --inject) act on exactly the pulses they
// name.

#include "plant_cycle.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <memory>
#include <vector>

#include "aom_receiver.h"
#include "retherm/aom_command_t.hpp"

namespace retherm::apps {
namespace {

constexpr std::int64_t kPulseUs = 333;
constexpr std::int64_t kWatchdogUs = 5000;
constexpr std::int64_t kA = 1001, kB = 2003;

std::unique_ptr<plant::SitePlant> Plant() {
  return std::make_unique<plant::SitePlant>(plant::ThermalSiteParams{}, plant::LaserParams{}, plant::OaProbeParams{});
}

AomEvent Command(std::int64_t source_id, std::int64_t t_us, double drive_level,
                 std::int8_t state = retherm::aom_command_t::STATE_CONTROLLING) {
  return AomEvent{t_us, drive_level, source_id, state};
}

TEST(PlantCycleTest, PulsesAreNumberedAndStampedAndTheLaserHeats) {
  auto p = Plant();
  PlantCycle cycle(p.get(), ProbeFaultPlan{}, kWatchdogUs, 0);
  retherm::oa_sample_t msg{};
  EXPECT_EQ(cycle.Fire(kPulseUs, &msg), 1);
  EXPECT_EQ(msg.seq, 0);
  EXPECT_EQ(msg.utime, kPulseUs);
  const double cold = msg.amplitude;
  EXPECT_GT(cold, 0.0);
  EXPECT_FALSE(cycle.Apply(Command(kA, 400, 1.0), 666));
  for (int k = 2; k <= 10; ++k) EXPECT_EQ(cycle.Fire(k * kPulseUs, &msg), 1);
  EXPECT_EQ(msg.seq, 9);
  EXPECT_EQ(cycle.pulses(), 10);
  EXPECT_GT(msg.amplitude, cold);  // the site warmed: the OA amplitude grows with temperature
  EXPECT_GT(cycle.max_temperature_c(), 21.0);
  EXPECT_GT(p->power_mw(), 0.0);
}

// A plant the host held for 3.7 ms: the probe's hardware fired its 11 pulses meanwhile, on its own clock,
// under the command the laser had (the bridge was held too). retherm-plant takes each at its own instant and
// publishes it late: the samples are those of a plant never held, numbered and stamped by their pulse, and
// the command that arrived during the hold acts only from its arrival on.
TEST(PlantCycleTest, PulsesTheHostHeldThePlantThroughAreTakenAtTheirOwnInstants) {
  auto held_plant = Plant(), steady_plant = Plant();
  PlantCycle held(held_plant.get(), ProbeFaultPlan{}, kWatchdogUs, 0);
  PlantCycle steady(steady_plant.get(), ProbeFaultPlan{}, kWatchdogUs, 0);
  retherm::oa_sample_t h{}, s{};
  for (PlantCycle* c : {&held, &steady}) EXPECT_FALSE(c->Apply(Command(kA, 0, 1.0), 0));
  std::vector<double> steady_amplitude;
  for (int k = 1; k <= 12; ++k) {
    ASSERT_EQ(steady.Fire(k * kPulseUs, &s), 1);
    steady_amplitude.push_back(s.amplitude);
  }
  ASSERT_EQ(held.Fire(kPulseUs, &h), 1);
  // held from pulse 2 to 12 (3.7 ms), then the pulses at their instants, before the new command
  for (int k = 2; k <= 12; ++k) {
    ASSERT_EQ(held.Fire(k * kPulseUs, &h), 1);
    held.CountLatePulse();
    EXPECT_EQ(h.seq, k - 1);
    EXPECT_EQ(h.utime, k * kPulseUs);
    EXPECT_DOUBLE_EQ(h.amplitude, steady_amplitude[static_cast<std::size_t>(k - 1)]);
  }
  EXPECT_EQ(held.late_pulses(), 11);
  EXPECT_EQ(held.pulses(), 12);
  EXPECT_EQ(held.dropped_pulses(), 0);
  EXPECT_DOUBLE_EQ(held_plant->power_mw(), steady_plant->power_mw());             // the laser held its command
  EXPECT_FALSE(held.Apply(Command(kA, 12 * kPulseUs, 0.0), 12 * kPulseUs + 10));  // arrived at the end
  ASSERT_EQ(held.Fire(13 * kPulseUs, &h), 1);
  EXPECT_EQ(held_plant->power_mw(), 0.0);
}

TEST(PlantCycleTest, ASecondSourceHoldsTheLaserOff) {
  auto p = Plant();
  PlantCycle cycle(p.get(), ProbeFaultPlan{}, kWatchdogUs, 0);
  retherm::oa_sample_t msg{};
  EXPECT_FALSE(cycle.Apply(Command(kA, 0, 1.0), 0));
  EXPECT_GT(p->power_mw(), 0.0);
  EXPECT_TRUE(cycle.Apply(Command(kB, 100, 1.0), 100));  // the conflict begins: reported once
  EXPECT_EQ(p->power_mw(), 0.0);
  EXPECT_FALSE(cycle.Apply(Command(kA, 1000, 1.0), 1000));
  EXPECT_EQ(p->power_mw(), 0.0);         // the owner is held off too
  EXPECT_EQ(cycle.Fire(1100, &msg), 1);  // the probe still fires
  EXPECT_EQ(cycle.arbiter().conflicts(), 1);
}

TEST(PlantCycleTest, ACommandIsAppliedNoLaterThanThePulse) {
  // A command stamped after the pulse (a receipt racing the probe's clock) acts at the pulse.
  auto p = Plant();
  PlantCycle cycle(p.get(), ProbeFaultPlan{}, kWatchdogUs, 0);
  retherm::oa_sample_t msg{};
  ASSERT_EQ(cycle.Fire(1000, &msg), 1);
  cycle.Apply(Command(kA, 1500, 1.0), 1200);
  ASSERT_EQ(cycle.Fire(1200, &msg), 1);  // time never runs backwards in the plant
  EXPECT_GT(p->power_mw(), 0.0);
}

TEST(PlantCycleTest, DropEveryWithholdsTheLastOfEachN) {
  auto p = Plant();
  PlantCycle cycle(p.get(), ProbeFaultPlan{}, kWatchdogUs, 3);
  retherm::oa_sample_t msg{};
  std::vector<std::int64_t> withheld;
  for (int k = 1; k <= 9; ++k) {
    if (cycle.Fire(k * kPulseUs, &msg) == 0) withheld.push_back(msg.seq);
  }
  EXPECT_EQ(withheld, std::vector<std::int64_t>({2, 5, 8}));
  EXPECT_EQ(cycle.dropped_pulses(), 3);
  EXPECT_EQ(cycle.pulses(), 9);
}

TEST(PlantCycleTest, AFaultActsOnlyOnceArmedByTheLoopStart) {
  auto p = Plant();
  ProbeFaultPlan plan;
  plan.kind = ProbeFaultKind::kDuplicate;
  plan.at_ms = 1.0;
  plan.count = 2;
  PlantCycle cycle(p.get(), plan, kWatchdogUs, 0);
  retherm::oa_sample_t msg{};
  // Calibrating: not armed, whatever the time.
  cycle.Apply(Command(kA, 0, 0.0, retherm::aom_command_t::STATE_CALIBRATING), 0);
  for (int k = 1; k <= 6; ++k) EXPECT_EQ(cycle.Fire(k * kPulseUs, &msg), 1);
  EXPECT_FALSE(cycle.injector().armed());
  // The first CONTROLLING command arms it; 1 ms later two pulses go out twice.
  const std::int64_t t0 = 7 * kPulseUs;
  cycle.Apply(Command(kA, t0, 0.5), t0);
  EXPECT_TRUE(cycle.injector().armed());
  std::vector<int> sends;
  for (int k = 1; k <= 6; ++k) sends.push_back(cycle.Fire(t0 + k * kPulseUs, &msg));
  EXPECT_EQ(sends, std::vector<int>({1, 1, 1, 2, 2, 1}));  // 0.999 ms after the loop start is not yet 1 ms
  EXPECT_EQ(cycle.injector().injected(), 2);
}

TEST(PlantCycleTest, AGapFaultLosesPulses) {
  auto p = Plant();
  ProbeFaultPlan plan;
  plan.kind = ProbeFaultKind::kGap;
  plan.at_ms = 0.0;
  plan.count = 3;
  PlantCycle cycle(p.get(), plan, kWatchdogUs, 0);
  retherm::oa_sample_t msg{};
  cycle.Apply(Command(kA, 0, 0.5), 0);
  int sent = 0;
  for (int k = 1; k <= 10; ++k) sent += cycle.Fire(k * kPulseUs, &msg);
  EXPECT_EQ(sent, 7);
  EXPECT_EQ(cycle.pulses(), 10);
  EXPECT_EQ(cycle.dropped_pulses(), 0);  // lost by the fault, not by --drop-every
}

lcm::ReceiveBuffer Buffer(std::vector<std::uint8_t>* bytes) {
  return lcm::ReceiveBuffer{bytes->data(), static_cast<std::uint32_t>(bytes->size()), 0};
}

std::vector<std::uint8_t> Encoded(const retherm::aom_command_t& m) {
  std::vector<std::uint8_t> b(static_cast<std::size_t>(m.getEncodedSize()));
  (void)m.encode(b.data(), 0, static_cast<int>(b.size()));
  return b;
}

TEST(AomReceiverTest, QueuesEachCommandStampedOnArrival) {
  auto queue = std::make_unique<AomQueue>();
  AomReceiver rx(queue.get());
  retherm::aom_command_t m{};
  m.utime = 1'000'000;
  m.source_id = kA;
  m.drive_level = 0.25;
  m.state = retherm::aom_command_t::STATE_CONTROLLING;
  std::vector<std::uint8_t> bytes = Encoded(m);
  const lcm::ReceiveBuffer rb = Buffer(&bytes);
  rx.OnAomAt(&rb, 1'000'150);
  AomEvent e;
  ASSERT_TRUE(queue->Pop(&e));
  EXPECT_EQ(e.t_us, 1'000'150);
  EXPECT_EQ(e.source_id, kA);
  EXPECT_EQ(e.drive_level, 0.25);
  EXPECT_EQ(e.state, +retherm::aom_command_t::STATE_CONTROLLING);
  EXPECT_EQ(rx.received.load(), 1);
  EXPECT_EQ(rx.transit.count(), 1);
  EXPECT_EQ(rx.transit.QuantileUs(0.5), 150.0);
  // A stamp not on this clock is delivered but not counted as a transit time.
  m.utime = 5;
  bytes = Encoded(m);
  const lcm::ReceiveBuffer far = Buffer(&bytes);
  rx.OnAomAt(&far, 9'000'000);
  EXPECT_TRUE(queue->Pop(&e));
  EXPECT_EQ(rx.transit.count(), 1);
}

TEST(AomReceiverTest, CountsWhatDoesNotDecodeAndWhatDoesNotFit) {
  auto queue = std::make_unique<AomQueue>();
  AomReceiver rx(queue.get());
  std::vector<std::uint8_t> junk = {1, 2, 3, 4, 5, 6, 7, 8, 9};
  const lcm::ReceiveBuffer bad = Buffer(&junk);
  rx.OnAomAt(&bad, 1);
  rx.OnAomAt(nullptr, 1);
  EXPECT_EQ(rx.undecodable.load(), 2);
  EXPECT_EQ(rx.received.load(), 0);
  std::vector<std::uint8_t> bytes = Encoded(retherm::aom_command_t{});
  bytes.push_back(0);  // one byte too many: not exactly one message
  const lcm::ReceiveBuffer trailing = Buffer(&bytes);
  rx.OnAomAt(&trailing, 1);
  EXPECT_EQ(rx.undecodable.load(), 3);
  bytes.pop_back();
  const lcm::ReceiveBuffer good = Buffer(&bytes);
  for (std::size_t i = 0; i < AomQueue::kCapacity + 1; ++i) rx.OnAomAt(&good, 1);
  EXPECT_EQ(rx.overflow.load(), 1);
  EXPECT_EQ(rx.received.load(), static_cast<std::int64_t>(AomQueue::kCapacity + 1));
}

TEST(PlantCycleTest, TheActuationDelayAppliesEachCommandLaterInOrderAndReportsIt) {
  auto p = Plant();
  ActuationDelay delay;
  delay.delay_us = 400.0;
  PlantCycle cycle(p.get(), ProbeFaultPlan{}, kWatchdogUs, 0, delay);
  retherm::oa_sample_t msg{};
  AomEvent e = Command(kA, 1000, 1.0);
  e.seq = 17;
  e.utime = 950;
  cycle.Apply(e, 1000);
  EXPECT_EQ(p->power_mw(), 0.0);  // not yet: it takes effect at 1400 us
  AppliedCommand applied[PlantCycle::kApplied];
  EXPECT_EQ(cycle.TakeApplied(applied), 0);
  (void)cycle.Fire(1333, &msg);
  EXPECT_EQ(p->power_mw(), 0.0);
  (void)cycle.Fire(1666, &msg);  // the pulse after 1400 us: applied then, integrated from 1400 us
  EXPECT_GT(p->power_mw(), 0.0);
  ASSERT_EQ(cycle.TakeApplied(applied), 1);
  EXPECT_EQ(applied[0].seq, 17);
  EXPECT_EQ(applied[0].utime, 950);
  EXPECT_EQ(applied[0].source_id, kA);
  EXPECT_EQ(applied[0].applied_us, 1400);
  EXPECT_DOUBLE_EQ(applied[0].power_mw, p->power_mw());
  EXPECT_EQ(cycle.TakeApplied(applied), 0);  // taken once
  // The same site with the command at 1400 us exactly: the same temperature at 1666 us.
  auto q = Plant();
  q->Command(1.0, 1400);
  (void)q->Pulse(1666);
  EXPECT_DOUBLE_EQ(p->temperature_c(), q->temperature_c());
  // Two commands: the second, sent later, never takes effect before the first.
  AomEvent off = Command(kA, 2000, 0.0);
  off.seq = 18;
  cycle.Apply(off, 2000);
  (void)cycle.Fire(2333, &msg);
  EXPECT_GT(p->power_mw(), 0.0);
  (void)cycle.Fire(2666, &msg);
  EXPECT_EQ(p->power_mw(), 0.0);
  ASSERT_EQ(cycle.TakeApplied(applied), 1);
  EXPECT_EQ(applied[0].applied_us, 2400);
}

TEST(PlantCycleTest, WithoutADelayACommandTakesEffectOnArrival) {
  auto p = Plant();
  PlantCycle cycle(p.get(), ProbeFaultPlan{}, kWatchdogUs, 0);
  AomEvent e = Command(kA, 500, 1.0);
  e.seq = 3;
  cycle.Apply(e, 600);
  EXPECT_GT(p->power_mw(), 0.0);
  AppliedCommand applied[PlantCycle::kApplied];
  ASSERT_EQ(cycle.TakeApplied(applied), 1);
  EXPECT_EQ(applied[0].applied_us, 500);
  // A second source's command is held off and reported with no power.
  AomEvent other = Command(kB, 700, 1.0);
  other.seq = 1;
  cycle.Apply(other, 700);
  ASSERT_EQ(cycle.TakeApplied(applied), 1);
  EXPECT_EQ(applied[0].source_id, kB);
  EXPECT_EQ(applied[0].power_mw, 0.0);
}

TEST(SitePlantTest, ThePeakBetweenEventsIsExact) {
  auto p = Plant();
  p->Command(1.0, 0);
  (void)p->Pulse(1000);
  p->Command(0.0, 1200);  // the peak: when the heating command is replaced
  (void)p->Pulse(2000);
  auto q = Plant();
  q->Command(1.0, 0);
  (void)q->Pulse(1200);
  EXPECT_DOUBLE_EQ(p->TakePeakC(), q->temperature_c());
  EXPECT_DOUBLE_EQ(p->TakePeakC(), p->temperature_c());  // from now on: the present temperature
  EXPECT_DOUBLE_EQ(p->max_temperature_c(), q->temperature_c());
}

}  // namespace
}  // namespace retherm::apps
