// Tests of the engine's receive side (cpp/apps/engine_receiver.h) and of its
// publisher (cpp/apps/engine_publisher.h), over LCM's in-process queue
// (memq://, which the URL policy allows only for such tests): samples and
// commands reach their queues, the doorbell rings when a step is due, a bad
// request is answered with a REJECTED result, and what does not decode or
// comes from another engine is counted.

#include "engine_receiver.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "channels.h"
#include "engine_publisher.h"
#include "lcm_translate.h"
#include "lcm_url.h"

namespace retherm::apps {
namespace {

using ::testing::HasSubstr;

constexpr std::int64_t kOurs = 1001;

/// LCM inside this process, with the URL policy's consent.
std::unique_ptr<lcm::LCM> TestLcm() {
  EXPECT_EQ(CheckLcmUrl("memq://", /*allow_memq=*/true), "");
  auto lcm = std::make_unique<lcm::LCM>("memq://");
  EXPECT_TRUE(lcm->good());
  return lcm;
}

/// Collects what is published on one channel, decoded as the apps decode
/// (subscribed through SubscribeRaw: UBSan reports LCM's typed C++
/// trampoline as a member call on a null object).
template <typename Message>
struct Inbox {
  void OnRaw(const lcm::ReceiveBuffer* rbuf) {
    Message m{};
    EXPECT_TRUE(Decode(rbuf, &m));
    messages.push_back(m);
  }
  void Subscribe(lcm::LCM& lcm, const char* channel) { SubscribeRaw<Inbox, &Inbox::OnRaw>(lcm, channel, this); }
  std::vector<Message> messages;
};

/// Dispatches everything published so far.
void Deliver(lcm::LCM& lcm) {
  while (lcm.handleTimeout(0) > 0) {
  }
}

template <typename Message>
lcm::ReceiveBuffer Encoded(const Message& m, std::vector<std::uint8_t>* bytes) {
  bytes->resize(static_cast<std::size_t>(m.getEncodedSize()));
  (void)m.encode(bytes->data(), 0, static_cast<int>(bytes->size()));
  return lcm::ReceiveBuffer{bytes->data(), static_cast<std::uint32_t>(bytes->size()), 0};
}

class EngineReceiverTest : public ::testing::Test {
 protected:
  EngineReceiverTest()
      : lcm_(TestLcm()),
        config_(engine::EngineConfig::Paper()),
        oa_(std::make_unique<OaQueue>()),
        commands_(std::make_unique<CommandQueue>()),
        rx_(lcm_.get(), &config_, oa_.get(), &bell_, commands_.get()) {
    rx_.source_id = kOurs;
    results_.Subscribe(*lcm_, kShotResultChannel);
  }

  static retherm::oa_sample_t Sample(std::int64_t seq, double amplitude = 500.0) {
    retherm::oa_sample_t m{};
    m.seq = seq;
    m.utime = seq >= 0 && seq < 1'000'000 ? 1000 + seq * 333 : 1000;  // no overflow for the implausible ones
    m.amplitude = amplitude;
    m.pulse_energy_uj = 1.0;
    return m;
  }

  static retherm::shot_request_t Request(std::int64_t shot_id, double aim_c) {
    retherm::shot_request_t m{};
    m.shot_id = shot_id;
    m.aim_c = aim_c;
    m.duration_ms = 100.0;
    return m;
  }

  std::unique_ptr<lcm::LCM> lcm_;
  engine::EngineConfig config_;
  std::unique_ptr<OaQueue> oa_;
  std::unique_ptr<CommandQueue> commands_;
  Doorbell bell_;
  EngineReceiver rx_;
  Inbox<retherm::shot_result_t> results_;
};

TEST_F(EngineReceiverTest, SamplesAreQueuedAndTheBellRingsOnTheLastPulseOfAGroup) {
  // The paper's config averages 3 pulses per step: pulses 2, 5, ... complete a group.
  std::vector<std::uint32_t> rings;
  for (std::int64_t seq = 0; seq < 6; ++seq) {
    const retherm::oa_sample_t m = Sample(seq);
    rx_.OnOaAt(&m, 5'000'000 + seq * 333'000);
    rings.push_back(bell_.Peek());
  }
  EXPECT_EQ(rings, std::vector<std::uint32_t>({0, 0, 1, 1, 1, 2}));
  ReceivedSample r;
  for (std::int64_t seq = 0; seq < 6; ++seq) {
    ASSERT_TRUE(oa_->Pop(&r));
    EXPECT_EQ(r.sample.seq, seq);
    EXPECT_EQ(r.receipt_ns, 5'000'000 + seq * 333'000);
    EXPECT_EQ(r.probe_us, 1000 + seq * 333);
  }
  EXPECT_FALSE(oa_->Pop(&r));
  EXPECT_EQ(rx_.undecodable.load(), 0);
}

TEST_F(EngineReceiverTest, AnInvalidSampleRingsAtOnce) {
  const retherm::oa_sample_t m = Sample(0, std::numeric_limits<double>::quiet_NaN());
  rx_.OnOaAt(&m, 1'000'000);
  EXPECT_EQ(bell_.Peek(), 1u);  // the first pulse of a group, but the laser must go off now
  ReceivedSample r;
  EXPECT_TRUE(oa_->Pop(&r));  // and the control thread sees it
}

TEST_F(EngineReceiverTest, ASampleWithoutAPlausiblePulseCounterIsDropped) {
  for (const std::int64_t seq : {std::int64_t{-1}, ProbeLock::kMaxSeq, std::numeric_limits<std::int64_t>::max()}) {
    const retherm::oa_sample_t m = Sample(seq);
    rx_.OnOaAt(&m, 1'000'000);
  }
  ReceivedSample r;
  EXPECT_FALSE(oa_->Pop(&r));
  EXPECT_EQ(rx_.undecodable.load(), 3);
  EXPECT_EQ(bell_.Peek(), 0u);
}

TEST_F(EngineReceiverTest, SamplesBeyondTheQueueAreCountedNotQueued) {
  for (std::int64_t seq = 0; seq < static_cast<std::int64_t>(OaQueue::kCapacity) + 3; ++seq) {
    const retherm::oa_sample_t m = Sample(seq);
    rx_.OnOaAt(&m, 1'000'000 + seq);
  }
  EXPECT_EQ(rx_.oa_overflow.load(), 3);
}

TEST_F(EngineReceiverTest, AValidShotRequestIsQueuedAsACommand) {
  const retherm::shot_request_t m = Request(7, 42.0);
  rx_.OnShot(&m);
  Command c;
  ASSERT_TRUE(commands_->Pop(&c));
  EXPECT_EQ(c.kind, Command::kShot);
  EXPECT_EQ(c.request.shot_id, 7);
  EXPECT_EQ(c.request.aim_c, 42.0);
  Deliver(*lcm_);
  EXPECT_TRUE(results_.messages.empty());
}

TEST_F(EngineReceiverTest, AnInvalidShotRequestIsRejectedAtOnce) {
  const retherm::shot_request_t m = Request(8, 95.0);  // above the config's 70 degC limit
  rx_.OnShot(&m);
  Command c;
  EXPECT_FALSE(commands_->Pop(&c));
  Deliver(*lcm_);
  ASSERT_EQ(results_.messages.size(), 1u);
  const retherm::shot_result_t& r = results_.messages[0];
  EXPECT_EQ(r.shot_id, 8);
  EXPECT_EQ(r.outcome, +retherm::shot_result_t::OUTCOME_REJECTED);
  EXPECT_EQ(r.aim_c, 95.0);
  EXPECT_THAT(r.reason, HasSubstr("shot.aim_c = 95"));
  EXPECT_TRUE(std::isnan(r.t_rise_ms));
}

TEST_F(EngineReceiverTest, AFullCommandQueueRejectsTheRequest) {
  for (std::size_t i = 0; i < CommandQueue::kCapacity; ++i) {
    const retherm::shot_request_t m = Request(static_cast<std::int64_t>(i) + 1, 40.0);
    rx_.OnShot(&m);
  }
  const retherm::shot_request_t m = Request(99, 40.0);
  rx_.OnShot(&m);
  Deliver(*lcm_);
  ASSERT_EQ(results_.messages.size(), 1u);
  EXPECT_EQ(results_.messages[0].shot_id, 99);
  EXPECT_EQ(results_.messages[0].reason, "engine command queue full");
}

TEST_F(EngineReceiverTest, OperatorCommands) {
  retherm::engine_command_t m{};
  m.command = retherm::engine_command_t::COMMAND_ABORT;
  rx_.OnCommand(&m);
  m.command = 42;  // unknown: ignored
  rx_.OnCommand(&m);
  m.command = retherm::engine_command_t::COMMAND_RESET;
  rx_.OnCommand(&m);
  Command c;
  ASSERT_TRUE(commands_->Pop(&c));
  EXPECT_EQ(c.kind, Command::kAbort);
  ASSERT_TRUE(commands_->Pop(&c));
  EXPECT_EQ(c.kind, Command::kReset);
  EXPECT_FALSE(commands_->Pop(&c));
}

TEST_F(EngineReceiverTest, OtherEnginesAreCountedOursAreNot) {
  retherm::aom_command_t aom{};
  aom.source_id = kOurs;
  rx_.OnAom(&aom);
  retherm::engine_status_t status{};
  status.source_id = kOurs;
  rx_.OnStatus(&status);
  EXPECT_EQ(rx_.foreign_commands.load(), 0);
  EXPECT_EQ(rx_.foreign_status.load(), 0);
  aom.source_id = 4243;
  rx_.OnAom(&aom);
  EXPECT_EQ(rx_.foreign_commands.load(), 1);
  EXPECT_EQ(rx_.foreign_source.load(), 4243);
  status.source_id = 5001;
  rx_.OnStatus(&status);
  EXPECT_EQ(rx_.foreign_status.load(), 1);
  EXPECT_EQ(rx_.foreign_source.load(), 5001);
}

TEST_F(EngineReceiverTest, TheSubscribedHandlersDecodeWhatArrivesAndCountWhatDoesNot) {
  rx_.SubscribeAll(*lcm_);
  retherm::oa_sample_t s = Sample(0);
  lcm_->publish(kOaSampleChannel, &s);
  retherm::aom_command_t foreign{};
  foreign.source_id = 77;
  lcm_->publish(kAomCommandChannel, &foreign);
  const std::uint8_t junk[5] = {1, 2, 3, 4, 5};
  lcm_->publish(kOaSampleChannel, junk, sizeof junk);
  lcm_->publish(kShotRequestChannel, junk, sizeof junk);
  // A status whose string length field lies (negative: the decoder would trust it).
  retherm::engine_status_t status{};
  status.fault_reason = "ok";
  std::vector<std::uint8_t> bytes;
  (void)Encoded(status, &bytes);
  const std::vector<std::uint8_t> field = {0, 0, 0, 3, 'o', 'k', 0};  // big-endian length with the NUL, then the text
  const auto at = std::search(bytes.begin(), bytes.end(), field.begin(), field.end());
  ASSERT_NE(at, bytes.end());
  std::fill(at, at + 4, 0xff);
  lcm_->publish(kEngineStatusChannel, bytes.data(), static_cast<unsigned int>(bytes.size()));
  Deliver(*lcm_);
  ReceivedSample r;
  EXPECT_TRUE(oa_->Pop(&r));
  EXPECT_EQ(r.sample.seq, 0);
  EXPECT_FALSE(oa_->Pop(&r));
  EXPECT_EQ(rx_.foreign_commands.load(), 1);
  EXPECT_EQ(rx_.foreign_status.load(), 0);
  EXPECT_EQ(rx_.undecodable.load(), 3);  // the junk on two channels and the lying status
}

TEST(EnginePublisherTest, DrainsTheOutboxOntoItsChannelsAndLogsEachShot) {
  std::unique_ptr<lcm::LCM> lcm = TestLcm();
  Inbox<retherm::shot_result_t> results;
  Inbox<retherm::engine_status_t> statuses;
  results.Subscribe(*lcm, kShotResultChannel);
  statuses.Subscribe(*lcm, kEngineStatusChannel);
  auto outbox = std::make_unique<Outbox>();
  Outgoing* o = outbox->BeginPush();
  o->kind = Outgoing::kStatus;
  o->status.source_id = kOurs;
  o->status.cycles = 123;
  outbox->CommitPush();
  o = outbox->BeginPush();
  o->kind = Outgoing::kResult;
  o->record.request.shot_id = 17;
  o->record.metrics.t_rise_ms = 12.5;
  outbox->CommitPush();
  o = outbox->BeginPush();
  o->kind = Outgoing::kRejected;
  o->shot_id = 18;
  CopyReason(o->reason, sizeof o->reason, "engine busy or faulted");
  outbox->CommitPush();

  std::FILE* log = std::tmpfile();
  ASSERT_NE(log, nullptr);
  EXPECT_EQ(DrainOutbox(outbox.get(), lcm.get(), log), 3);
  EXPECT_EQ(outbox->Front(), nullptr);
  EXPECT_EQ(DrainOutbox(outbox.get(), lcm.get(), log), 0);
  Deliver(*lcm);
  ASSERT_EQ(statuses.messages.size(), 1u);
  EXPECT_EQ(statuses.messages[0].cycles, 123);
  ASSERT_EQ(results.messages.size(), 2u);
  EXPECT_EQ(results.messages[0].shot_id, 17);
  EXPECT_EQ(results.messages[0].outcome, +retherm::shot_result_t::OUTCOME_DONE);
  EXPECT_EQ(results.messages[1].shot_id, 18);
  EXPECT_EQ(results.messages[1].outcome, +retherm::shot_result_t::OUTCOME_REJECTED);

  std::rewind(log);
  std::string text(4096, '\0');
  text.resize(std::fread(text.data(), 1, text.size(), log));
  std::fclose(log);
  EXPECT_THAT(text, HasSubstr("retherm-engine: shot 17 DONE: rise 12.50 ms"));
  EXPECT_THAT(text, HasSubstr("retherm-engine: shot 18 rejected: engine busy or faulted"));
  EXPECT_THAT(text, ::testing::Not(HasSubstr("status")));  // status is not logged
}

}  // namespace
}  // namespace retherm::apps
