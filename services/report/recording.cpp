// ReadRecording: the recording's topics decoded into the report's series.
#include <hfv/msg/hfvPubSubTypes.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <opencv2/imgproc.hpp>
#include <string>

#include "dds/decode.hpp"
#include "dds/topics.hpp"
#include "mcap/mcap.hpp"
#include "report/report.hpp"

namespace hfv::reporting {

namespace msg = hfv::msg;
namespace topics = hfv::dds::topics;

namespace {

// ---------------------------------------------------------------------------------------------------------
// Decoding

/// Deserialises a recorded CDR payload (encapsulation header included) with the generated type.
template <class PST>
bool Decode(const mcap::Message& m, typename PST::type* out) {
  return hfv::dds::DeserializeBytes<PST>(m.data.data(), m.data.size(), *out);
}

template <class T>
void Stamp(const T& m, uint64_t* tick, int64_t* stamp_ns) {
  *tick = m.header().tick();
  *stamp_ns = m.header().stamp_ns();
}

// One decoder per drawn topic: each appends the message's row to `rec` and returns false if it did not decode.

bool AddFeatures(const mcap::Message& m, Recording* rec) {
  msg::Features f;
  if (!Decode<msg::FeaturesPubSubType>(m, &f)) return false;
  FeatureRow r;
  Stamp(f, &r.tick, &r.stamp_ns);
  std::copy(f.s_px().begin(), f.s_px().end(), r.s_px.begin());
  r.valid = f.valid();
  rec->features.push_back(r);
  return true;
}

bool AddTargets(const mcap::Message& m, Recording* rec) {
  msg::SpotTargets s;
  if (!Decode<msg::SpotTargetsPubSubType>(m, &s)) return false;
  TargetsRow r;
  Stamp(s, &r.tick, &r.stamp_ns);
  for (uint32_t j = 0; j < std::min<uint32_t>(s.count(), msg::kMaxSpots); ++j) {
    const msg::SpotTarget& st = s.spots()[j];
    if (st.spot_id() >= hfv::msg::kMaxSpots) continue;
    std::copy(st.s_d_px().begin(), st.s_d_px().end(), r.s_d_px[st.spot_id()].begin());
    r.valid[st.spot_id()] = st.valid();
  }
  rec->targets.push_back(r);
  return true;
}

bool AddTruth(const mcap::Message& m, Recording* rec) {
  msg::GroundTruth g;
  if (!Decode<msg::GroundTruthPubSubType>(m, &g)) return false;
  TruthRow r;
  Stamp(g, &r.tick, &r.stamp_ns);
  r.normal_force_n = g.normal_force_n();
  r.min_force_n = g.min_normal_force_n();
  r.peak_force_n = g.peak_normal_force_n();
  rec->truth.push_back(r);
  return true;
}

bool AddWrench(const mcap::Message& m, Recording* rec) {
  msg::FilteredWrench w;
  if (!Decode<msg::FilteredWrenchPubSubType>(m, &w)) return false;
  WrenchRow r;
  Stamp(w, &r.tick, &r.stamp_ns);
  const auto& f = w.force_n();
  r.norm_n = std::sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]);
  r.fz_n = f[2];
  r.in_contact = w.in_contact();
  rec->wrench.push_back(r);
  return true;
}

bool AddControl(const mcap::Message& m, Recording* rec) {
  msg::ControlStatus s;
  if (!Decode<msg::ControlStatusPubSubType>(m, &s)) return false;
  ControlRow r;
  Stamp(s, &r.tick, &r.stamp_ns);
  r.servo_error_px = s.servo_error_px_rms();
  r.image_error_px = s.image_error_px_rms();
  r.mode = s.mode();
  r.target_spot = s.target_spot();
  rec->control.push_back(r);
  return true;
}

bool AddJoints(const mcap::Message& m, Recording* rec) {
  msg::JointState js;
  if (!Decode<msg::JointStatePubSubType>(m, &js)) return false;
  JointRow r;
  Stamp(js, &r.tick, &r.stamp_ns);
  std::copy(js.position().begin(), js.position().end(), r.q.begin());
  rec->joints.push_back(r);
  return true;
}

bool AddEcmJoints(const mcap::Message& m, Recording* rec) {
  msg::JointState js;
  if (!Decode<msg::JointStatePubSubType>(m, &js)) return false;
  EcmJointRow r;
  Stamp(js, &r.tick, &r.stamp_ns);
  std::copy(js.position().begin(), js.position().begin() + r.q.size(), r.q.begin());
  rec->ecm_joints.push_back(r);
  return true;
}

bool AddCameraPose(const mcap::Message& m, Recording* rec) {
  msg::CartesianPose cp;
  if (!Decode<msg::CartesianPosePubSubType>(m, &cp)) return false;
  CameraPoseRow r;
  Stamp(cp, &r.tick, &r.stamp_ns);
  std::copy(cp.position_m().begin(), cp.position_m().end(), r.p_EC_m.begin());
  std::copy(cp.orientation_xyzw().begin(), cp.orientation_xyzw().end(), r.q_EC_xyzw.begin());
  r.valid = cp.valid();
  rec->camera_poses.push_back(r);
  return true;
}

bool AddTask(const mcap::Message& m, Recording* rec) {
  msg::TaskState s;
  if (!Decode<msg::TaskStatePubSubType>(m, &s)) return false;
  TaskRow r;
  Stamp(s, &r.tick, &r.stamp_ns);
  r.phase = s.phase();
  r.current_spot = s.current_spot();
  r.spot_count = s.spot_count();
  std::copy(s.spots().begin(), s.spots().end(), r.spots.begin());
  rec->task.push_back(r);
  return true;
}

/// A camera frame as a BGR snapshot; false also for a frame whose size, step or encoding does not add up.
/// `image` is the caller's buffer for the (large) decoded message.
bool AddSnapshot(const mcap::Message& m, msg::CameraImage* image, Recording* rec) {
  if (!Decode<msg::CameraImagePubSubType>(m, image)) return false;
  const msg::CameraImage& im = *image;
  const int w = static_cast<int>(im.width()), h = static_cast<int>(im.height());
  const size_t step = im.step();
  const int channels = im.encoding() == msg::ENCODING_MONO8 ? 1 : 3;
  if (!(w > 0 && h > 0 && step >= static_cast<size_t>(w) * channels &&
        step * static_cast<size_t>(h) <= im.data().size() && im.encoding() <= msg::ENCODING_MONO8)) {
    return false;
  }
  const cv::Mat view(h, w, channels == 1 ? CV_8UC1 : CV_8UC3, const_cast<uint8_t*>(im.data().data()), step);
  Snapshot s;
  Stamp(im, &s.tick, &s.stamp_ns);
  if (im.encoding() == msg::ENCODING_RGB8) {
    cv::cvtColor(view, s.bgr, cv::COLOR_RGB2BGR);
  } else if (im.encoding() == msg::ENCODING_MONO8) {
    cv::cvtColor(view, s.bgr, cv::COLOR_GRAY2BGR);
  } else {
    s.bgr = view.clone();
  }
  rec->snapshots.push_back(std::move(s));
  return true;
}

/// The message into its topic's series; true for topics the report does not draw.
bool AddMessage(const mcap::Message& m, const std::string& t, msg::CameraImage* image, Recording* rec) {
  if (t == topics::kFeatures) return AddFeatures(m, rec);
  if (t == topics::kSpotTargets) return AddTargets(m, rec);
  if (t == topics::kGroundTruth) return AddTruth(m, rec);
  if (t == topics::kMeasuredCf) return AddWrench(m, rec);
  if (t == topics::kControlStatus) return AddControl(m, rec);
  if (t == topics::kMeasuredJs) return AddJoints(m, rec);
  if (t == topics::kTaskState) return AddTask(m, rec);
  if (t == topics::kEcmMeasuredJs) return AddEcmJoints(m, rec);
  if (t == topics::kEcmMeasuredCp) return AddCameraPose(m, rec);
  if (t == topics::kImage) return AddSnapshot(m, image, rec);
  return true;
}

}  // namespace

Recording ReadRecording(const std::string& mcap_path) {
  Recording rec;
  mcap::ReadOptions options;
  options.allow_truncated = true;
  // Large payloads (images) are decoded into this one buffer.
  auto image = std::make_unique<msg::CameraImage>();
  mcap::ReadSummary summary;
  try {
    summary = mcap::ReadFile(mcap_path, options, [&](const mcap::Message& m, const mcap::Channel& c) {
      if (!AddMessage(m, c.topic, image.get(), &rec)) ++rec.undecodable;
    });
  } catch (const mcap::McapError& e) {
    throw ReportError(mcap_path + ": " + e.what());
  }
  for (const auto& [id, n] : summary.messages_per_channel) {
    auto c = summary.channels.find(id);
    if (c != summary.channels.end()) rec.messages_per_topic[c->second.topic] += n;
  }
  rec.complete = summary.complete;
  auto by_tick = [](const auto& a, const auto& b) { return a.tick < b.tick; };
  // hfv-record writes in arrival order; a tick order is what the plots and the spot segments need.
  std::stable_sort(rec.task.begin(), rec.task.end(), by_tick);
  return rec;
}

}  // namespace hfv::reporting
