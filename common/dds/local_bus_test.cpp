// The in-process bus (local_bus.hpp) through the endpoints the services use: in-process participants, no DDS.
#include "dds/local_bus.hpp"

#include <gtest/gtest.h>
#include <unistd.h>
#include <hfv/msg/hfvPubSubTypes.h>

#include <array>
#include <chrono>
#include <memory>
#include <string>
#include <vector>

#include "dds/decode.hpp"
#include "dds/endpoint.hpp"
#include "dds/participant.hpp"
#include "wire/wire.hpp"

namespace hfv::dds {
namespace {

using namespace std::chrono_literals;
using ClockPST = msg::ClockPubSubType;
using DirectivePST = msg::DirectivePubSubType;

ParticipantOptions InProcess(const std::string& name) {
  ParticipantOptions o;
  o.name = name;
  o.in_process = true;
  return o;
}

// Each test on topics of its own: the bus is the process's, shared by every test of this binary.
std::string TopicName(const std::string& test) { return "test/" + test; }

msg::Clock ClockAt(uint64_t tick) {
  msg::Clock c;
  c.header().tick(tick);
  c.sim_time_ns(static_cast<int64_t>(tick) * 33000000);
  return c;
}

TEST(LocalBus, AParticipantInProcessHasNoDdsEntity) {
  Participant p(InProcess("a"));
  EXPECT_TRUE(p.in_process());
  EXPECT_EQ(p.get(), nullptr);
  EXPECT_EQ(p.publisher(), nullptr);
  EXPECT_EQ(p.subscriber(), nullptr);
  EXPECT_GT(p.local_number(), 0u);
  EXPECT_TRUE(p.Flush(1ms));
  EXPECT_THROW(p.GetGuardedTopic<ClockPST>("x"), DdsError);
}

TEST(LocalBus, EndpointsMatchByTopicNameAndEverySampleArrivesInOrder) {
  Participant pw(InProcess("writer")), pr(InProcess("reader"));
  const std::string topic = TopicName("order");
  auto w = std::make_unique<Writer<ClockPST>>(pw, topic, "lockstep.sensor");
  EXPECT_EQ(w->counters().matched.load(), 0);
  Reader<ClockPST> r(pr, topic, "lockstep.sensor");
  EXPECT_TRUE(w->WaitForMatched(1, 0ms));
  EXPECT_TRUE(r.WaitForMatched(1, 0ms));
  EXPECT_EQ(pr.MatchedOn(topic, false), 1);
  for (uint64_t n = 0; n < 5; ++n) {
    msg::Clock c = ClockAt(n);
    ASSERT_TRUE(w->Write(c));
  }
  for (uint64_t n = 0; n < 5; ++n) {
    msg::Clock got;
    ReceiveInfo info;
    ASSERT_TRUE(r.Pop(got, &info));
    EXPECT_EQ(got.header().tick(), n);
    EXPECT_EQ(got.header().seq(), n);  // Write numbers the samples
    EXPECT_EQ(got.sim_time_ns(), static_cast<int64_t>(n) * 33000000);
    EXPECT_TRUE(r.WriterMatched(info.writer));
    EXPECT_EQ(GuidPid(info.writer_guid), static_cast<long>(getpid() & 0xffff));
    // No DDS participant discovered this writer's: it is named from the GUID's layout.
    EXPECT_EQ(AnnouncedPid(info.writer_guid), -1);
    EXPECT_EQ(WriterName(info.writer_guid),
              "pid16 " + std::to_string(getpid() & 0xffff) + ", writer " + GuidText(info.writer_guid));
  }
  msg::Clock none;
  EXPECT_FALSE(r.Pop(none));
  // The writer leaves: the reader hears of it, as from a DDS listener.
  ReceiveInfo last;
  msg::Clock latest;
  ASSERT_TRUE(r.Latest(latest, &last));
  w.reset();
  EXPECT_EQ(r.counters().matched.load(), 0);
  EXPECT_FALSE(r.WriterMatched(last.writer));
}

TEST(LocalBus, AWriterOfAnotherVendorAndUndiscoveredIsNamedWithoutAPid) {
  std::array<uint8_t, 16> guid{};
  for (size_t i = 0; i < guid.size(); ++i) guid[i] = static_cast<uint8_t>(0xa0 + i);  // not eProsima's 01.0f
  EXPECT_EQ(GuidPid(guid), -1);
  EXPECT_EQ(AnnouncedPid(guid), -1);
  EXPECT_EQ(WriterName(guid), "pid unknown, writer " + GuidText(guid));
}

TEST(LocalBus, ADurableWritersLastSampleReachesALateReaderAndAVolatileOneDoesNot) {
  Participant pw(InProcess("writer")), pr(InProcess("reader"));
  const std::string durable = TopicName("durable"), volatile_topic = TopicName("volatile");
  Writer<DirectivePST> state(pw, durable, "lockstep.state");
  Writer<DirectivePST> command(pw, volatile_topic, "lockstep.command");
  for (uint32_t spot = 0; spot < 3; ++spot) {
    msg::Directive d;
    d.target_spot(static_cast<int32_t>(spot));
    ASSERT_TRUE(state.Write(d));
    ASSERT_TRUE(command.Write(d));
  }
  Reader<DirectivePST> late_state(pr, durable, "lockstep.state");
  Reader<DirectivePST> late_command(pr, volatile_topic, "lockstep.command");
  msg::Directive got;
  ASSERT_TRUE(late_state.Pop(got));
  EXPECT_EQ(got.target_spot(), 2);  // KEEP_LAST 1 on the writer: the last one only
  EXPECT_FALSE(late_state.Pop(got));
  EXPECT_FALSE(late_command.Pop(got));
}

TEST(LocalBus, TheValidatorAndTheOneWriterLatchWorkAsOverDds) {
  Participant pa(InProcess("a")), pb(InProcess("b")), pr(InProcess("reader"));
  const std::string topic = TopicName("latch");
  Reader<ClockPST> r(pr, topic, "lockstep.sensor", 64, [](const msg::Clock& c) { return c.sim_time_ns() >= 0; });
  r.AcceptOneWriter();
  auto a = std::make_unique<Writer<ClockPST>>(pa, topic, "lockstep.sensor");
  Writer<ClockPST> b(pb, topic, "lockstep.sensor");
  msg::Clock bad = ClockAt(1);
  bad.sim_time_ns(-1);
  ASSERT_TRUE(a->Write(bad));
  EXPECT_EQ(r.BadSamples(), 1u);
  msg::Clock c = ClockAt(2);
  ASSERT_TRUE(a->Write(c));  // latches a
  c = ClockAt(3);
  ASSERT_TRUE(b.Write(c));  // foreign: dropped
  EXPECT_EQ(r.ForeignSamples(), 1u);
  EXPECT_EQ(r.Queued(), 1u);
  a.reset();  // the latched writer leaves: the next writer is latched
  c = ClockAt(4);
  ASSERT_TRUE(b.Write(c));
  EXPECT_EQ(r.ForeignSamples(), 1u);
  msg::Clock got;
  ASSERT_TRUE(r.Pop(got));
  EXPECT_EQ(got.header().tick(), 2u);
  ASSERT_TRUE(r.Pop(got));
  EXPECT_EQ(got.header().tick(), 4u);
}

TEST(LocalBus, HandlerReadersSeeTheWrittenSampleItself) {
  Participant pw(InProcess("writer")), pr(InProcess("reader"));
  const std::string topic = TopicName("handler");
  const msg::Clock* seen_by_loan = nullptr;
  std::vector<uint64_t> taken;
  LoanReader<ClockPST> loan(pr, topic, "lockstep.sensor",
                            [&](const msg::Clock& c, const ReceiveInfo&) { seen_by_loan = &c; });
  TakeReader<ClockPST> take(pr, topic, "lockstep.sensor",
                            [&](const msg::Clock& c, const ReceiveInfo&) { taken.push_back(c.header().tick()); });
  Writer<ClockPST> w(pw, topic, "lockstep.sensor");
  EXPECT_EQ(w.counters().matched.load(), 2);
  msg::Clock c = ClockAt(7);
  ASSERT_TRUE(w.Write(c));
  EXPECT_EQ(seen_by_loan, &c);  // by reference, no copy
  EXPECT_EQ(taken, std::vector<uint64_t>{7});
  // A loaned write falls back to its own sample, delivered the same way.
  msg::Clock fallback;
  ASSERT_TRUE(w.WriteLoaned([](msg::Clock& m) { m.header().tick(8); }, fallback));
  EXPECT_EQ(w.LoanedWrites(), 0u);
  EXPECT_EQ(taken.back(), 8u);
}

TEST(LocalBus, ATapGetsTheCdrBytesButNotItsOwnParticipantsSamples) {
  Participant tool(InProcess("tool")), other(InProcess("other"));
  const wire::TopicSpec spec{TopicName("tap"), "hfv::msg::Clock", QosClass::kSensor};
  std::vector<wire::RawSample> got;
  auto tap = wire::MakeTap(tool, spec, 3, 16, [&](wire::RawSample&& s) { got.push_back(std::move(s)); });
  Writer<ClockPST> own(tool, spec.topic, "lockstep.sensor");
  Writer<ClockPST> w(other, spec.topic, "lockstep.sensor");
  EXPECT_EQ(tap->MatchedWriters(), 2);
  msg::Clock c = ClockAt(5);
  ASSERT_TRUE(own.Write(c));
  ASSERT_TRUE(w.Write(c));
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0].tap_id, 3u);
  EXPECT_EQ(got[0].tick, 5u);
  msg::Clock back;
  ClockPST type;
  ASSERT_TRUE(DeserializeBytes(type, got[0].cdr.data(), got[0].cdr.size(), back));
  EXPECT_EQ(back.sim_time_ns(), c.sim_time_ns());
  EXPECT_EQ(back.header().seq(), c.header().seq());
}

}  // namespace
}  // namespace hfv::dds
