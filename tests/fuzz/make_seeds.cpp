// fuzz_make_seeds OUT_DIR: writes the generated seed corpora of the fuzz targets (tests/fuzz/corpus/):
//   OUT_DIR/wire/     one sample of every wire type, little and big endian (byte 0: the type, as wire_fuzz.cpp)
//   OUT_DIR/journal/  journals and snapshots written by journal::JournalWriter / WriteSnapshot (byte 0: flags)
//   OUT_DIR/mcap/     small recordings written by mcap::Writer, complete and cut short (byte 0: flags)
// The config corpus is the repository's configs/*.pbtxt (copied by hand). Run after a change of a format.
#include <fastcdr/Cdr.h>
#include <fastcdr/FastBuffer.h>
#include <hfv/msg/hfvPubSubTypes.h>
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <iterator>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "dds/header.hpp"
#include "journal/journal.hpp"
#include "mcap/mcap.hpp"

namespace {

namespace msg = hfv::msg;

void WriteFile(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary);
  out << bytes;
  if (!out) throw std::runtime_error("cannot write " + path);
}

std::string ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// Byte 0 (the type index of wire_fuzz.cpp), the encapsulation header and the CDR of `m` in `endian`.
template <class Msg>
std::string Sample(uint8_t type_index, const Msg& m, eprosima::fastcdr::Cdr::Endianness endian) {
  std::vector<char> buffer(Msg::getMaxCdrSerializedSize() + 4);
  eprosima::fastcdr::FastBuffer fb(buffer.data(), buffer.size());
  eprosima::fastcdr::Cdr cdr(fb, endian, eprosima::fastcdr::Cdr::DDS_CDR);
  cdr.serialize_encapsulation();
  m.serialize(cdr);
  return std::string(1, static_cast<char>(type_index)) + std::string(buffer.data(), cdr.getSerializedDataLength());
}

template <class Msg>
void WireSeed(const std::string& dir, uint8_t type_index, const char* name, const Msg& m) {
  WriteFile(dir + "/" + name + "_le", Sample(type_index, m, eprosima::fastcdr::Cdr::LITTLE_ENDIANNESS));
  WriteFile(dir + "/" + name + "_be", Sample(type_index, m, eprosima::fastcdr::Cdr::BIG_ENDIANNESS));
}

template <class Msg>
void Stamped(Msg& m, const char* frame) {
  hfv::dds::Stamp(m, 42, 1'400'000'000, frame);
  m.header().seq(7);
}

void WireSeeds(const std::string& dir) {
  msg::MsgHeader h;
  h.tick(42);
  h.stamp_ns(1'400'000'000);
  WireSeed(dir, 0, "MsgHeader", h);
  msg::Clock clock;
  Stamped(clock, "");
  clock.mode(msg::CLOCK_MODE_LOCKSTEP);
  clock.sim_time_ns(1'400'000'000);
  clock.steps_per_tick(33);
  clock.physics_step_s(1e-3);
  WireSeed(dir, 1, "Clock", clock);
  msg::JointState js;
  Stamped(js, "R");
  for (int i = 0; i < 7; ++i) js.position()[i] = 0.1 * i;
  WireSeed(dir, 2, "JointState", js);
  msg::JointCommand jc;
  Stamped(jc, "R");
  jc.position()[2] = 0.12;
  jc.hold(true);
  WireSeed(dir, 3, "JointCommand", jc);
  msg::CartesianPose cp;
  Stamped(cp, "R");
  cp.position_m() = {0.01, -0.02, -0.12};
  cp.orientation_xyzw() = {0, 0, 0, 1};
  cp.valid(true);
  WireSeed(dir, 4, "CartesianPose", cp);
  msg::WrenchSample ws;
  ws.force_n() = {0.0, 0.1, 0.5};
  WireSeed(dir, 5, "WrenchSample", ws);
  msg::RawWrench rw;
  Stamped(rw, "S");
  rw.sample_period_s(1e-3);
  rw.count(33);
  for (int i = 0; i < 33; ++i) rw.samples()[i].force_n()[2] = 0.5;
  WireSeed(dir, 6, "RawWrench", rw);
  msg::FilteredWrench fw;
  Stamped(fw, "S");
  fw.force_n()[2] = 0.5;
  fw.healthy(true);
  fw.in_contact(true);
  fw.samples(33);
  WireSeed(dir, 7, "FilteredWrench", fw);
  auto image = std::make_unique<msg::CameraImage>();
  Stamped(*image, "C");
  image->width(640);
  image->height(480);
  image->step(1920);
  for (size_t i = 0; i < image->data().size(); i += 97) image->data()[i] = static_cast<uint8_t>(i);
  WriteFile(dir + "/CameraImage_le", Sample(8, *image, eprosima::fastcdr::Cdr::LITTLE_ENDIANNESS));
  msg::Features f;
  Stamped(f, "C");
  for (int i = 0; i < 8; ++i) f.s_px()[i] = 10.0 * i - 40.0;
  f.depth_m() = {0.1, 0.1, 0.1, 0.1};
  f.depth_source(msg::DEPTH_PNP);
  f.valid(true);
  f.ordering_confident(true);
  f.points_found(4);
  f.quality(0.9);
  WireSeed(dir, 9, "Features", f);
  msg::SpotTarget st;
  st.spot_id(2);
  st.valid(true);
  st.visible(true);
  st.normal_C() = {0, 0, -1};
  WireSeed(dir, 10, "SpotTarget", st);
  msg::SpotTargets sts;
  Stamped(sts, "C");
  sts.count(5);
  for (int i = 0; i < 5; ++i) {
    sts.spots()[i].spot_id(i);
    sts.spots()[i].valid(true);
    sts.spots()[i].latched(i == 1);
  }
  WireSeed(dir, 11, "SpotTargets", sts);
  msg::ControlStatus cs;
  Stamped(cs, "");
  cs.mode(msg::MODE_SERVO);
  cs.target_spot(1);
  cs.in_contact(true);
  cs.hold_reason(msg::HOLD_NONE);
  WireSeed(dir, 12, "ControlStatus", cs);
  msg::IkStatus ik;
  Stamped(ik, "");
  ik.converged(true);
  ik.iterations(3);
  WireSeed(dir, 13, "IkStatus", ik);
  msg::Directive d;
  Stamped(d, "");
  d.mode(msg::MODE_SERVO);
  d.target_spot(1);
  d.jaw_rad(0.3);
  WireSeed(dir, 14, "Directive", d);
  msg::TaskState ts;
  Stamped(ts, "");
  ts.phase(msg::PHASE_SERVO);
  ts.current_spot(1);
  ts.spot_count(5);
  ts.spots()[0] = msg::SPOT_DONE;
  ts.done_count(1);
  WireSeed(dir, 15, "TaskState", ts);
  msg::LandmarkColours lc;
  Stamped(lc, "");
  lc.spot_count(5);
  lc.spots()[1] = msg::SPOT_TARGET;
  WireSeed(dir, 16, "LandmarkColours", lc);
  msg::GroundTruth gt;
  Stamped(gt, "W");
  gt.X_WT_orientation_xyzw() = {0, 0, 0, 1};
  gt.sample_count(33);
  WireSeed(dir, 17, "GroundTruth", gt);
  msg::SimStatus ss;
  Stamped(ss, "");
  ss.holding(true);
  ss.hold_cause(msg::SIM_HOLD_WATCHDOG);
  ss.hold_started_ns(-1);
  ss.real_time_factor(6.5);
  WireSeed(dir, 18, "SimStatus", ss);
  msg::Heartbeat hb;
  Stamped(hb, "");
  hfv::dds::SetFixedString(hb.service(), "controller");
  hb.pid(1234);
  hb.state(msg::SERVICE_ACTIVE);
  WireSeed(dir, 19, "Heartbeat", hb);
  msg::ForceTare tare;
  Stamped(tare, "");
  tare.request_id(3);
  WireSeed(dir, 20, "ForceTare", tare);
  msg::OperatorCommand op;
  Stamped(op, "");
  op.action(msg::OPERATOR_PAUSE);
  op.request_id(4);
  hfv::dds::SetFixedString(op.origin(), "hfv-monitor@host pid 1");
  WireSeed(dir, 21, "OperatorCommand", op);
}

void JournalSeeds(const std::string& dir, const std::string& tmp) {
  const std::string path = tmp + "/seed.jnl";
  std::remove(path.c_str());
  {
    hfv::journal::JournalWriter w(path, hfv::journal::ReadJournal(path));
    hfv::journal::Record r;
    r.mutable_run_started()->set_spot_count(5);
    r.mutable_run_started()->set_config_name("default");
    w.Append(r);
    r.Clear();
    r.mutable_spot_selected()->set_spot(0);
    r.mutable_spot_selected()->set_attempt(1);
    w.Append(r);
    r.Clear();
    r.mutable_stitched()->set_spot(0);
    r.mutable_stitched()->mutable_metrics()->set_peak_force_n(0.52);
    w.Append(r);
    r.Clear();
    r.mutable_spot_aborted()->set_spot(1);
    r.mutable_spot_aborted()->set_reason(hfv::journal::FORCE_PREDICTED);
    w.Append(r);
  }
  const std::string jnl = ReadBytes(path);
  WriteFile(dir + "/journal", std::string(1, '\0') + jnl);
  WriteFile(dir + "/journal_fixcrc", std::string(1, '\2') + jnl);
  WriteFile(dir + "/journal_torn", std::string(1, '\0') + jnl.substr(0, jnl.size() - 5));
  WriteFile(dir + "/journal_zero_tail", std::string(1, '\0') + jnl + std::string(20, '\0'));
  hfv::journal::Snapshot s;
  s.set_last_seq(3);
  s.set_sim_time_ns(12'000'000'000);
  s.add_spots()->set_state(hfv::journal::SPOT_STATE_DONE);
  s.add_spots()->set_aborts(1);
  const std::string snp = hfv::journal::EncodeSnapshot(s);
  WriteFile(dir + "/snapshot", std::string(1, '\1') + snp);
  WriteFile(dir + "/snapshot_fixcrc", std::string(1, '\3') + snp);
  std::remove(path.c_str());
}

/// One small file: two channels, six messages, chunks of 200 bytes, compressed as `compression` says.
std::string McapSeedFile(const std::string& tmp, const std::string& compression) {
  const std::string path = tmp + "/seed.mcap";
  {
    hfv::mcap::WriterOptions options;
    options.chunk_size_bytes = 200;
    options.compression = compression;
    hfv::mcap::Writer w(path, options);
    const uint16_t schema = w.AddSchema("hfv::msg::ForceTare", "omgidl", "struct ForceTare { unsigned long long request_id; };");
    const uint16_t tare = w.AddChannel(schema, "hfv/force_tare", "cdr", {{"qos", "state"}});
    const uint16_t raw = w.AddChannel(0, "hfv/raw", "cdr");
    w.AddMetadata({"run", {{"config", "default"}}});
    for (uint32_t i = 0; i < 6; ++i) {
      const uint8_t body[12] = {0, 1, 0, 0, static_cast<uint8_t>(i), 0, 0, 0, 0, 0, 0, 0};
      w.WriteMessage(i % 2 == 0 ? tare : raw, i, 1000 + i, 1000 + i, body, sizeof body);
    }
    w.Close();
  }
  const std::string file = ReadBytes(path);
  std::remove(path.c_str());
  return file;
}

void McapSeeds(const std::string& dir, const std::string& tmp) {
  const std::string file = McapSeedFile(tmp, "");
  WriteFile(dir + "/complete", std::string(1, '\0') + file);
  WriteFile(dir + "/complete_nocrc", std::string(1, '\2') + file);
  WriteFile(dir + "/truncated", std::string(1, '\1') + file.substr(0, file.size() * 2 / 3));
  // zstd chunks (hfv-record's default): the reader's decompression path.
  const std::string zstd = McapSeedFile(tmp, "zstd");
  WriteFile(dir + "/complete_zstd", std::string(1, '\0') + zstd);
  WriteFile(dir + "/truncated_zstd", std::string(1, '\1') + zstd.substr(0, zstd.size() * 2 / 3));
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: fuzz_make_seeds OUT_DIR (with wire/, journal/ and mcap/ in it)\n";
    return 2;
  }
  const std::string out = argv[1];
  char tmp[] = "/tmp/hfv-seeds-XXXXXX";
  if (mkdtemp(tmp) == nullptr) return 1;
  WireSeeds(out + "/wire");
  JournalSeeds(out + "/journal", tmp);
  McapSeeds(out + "/mcap", tmp);
  rmdir(tmp);
  return 0;
}
