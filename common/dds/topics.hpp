// Every topic of hfv in one place: name, wire type and QoS class. Readers, writers, the recorders' topic list,
// each service's declared ports (service::Ports) and the DDS Security permissions (deploy/pki, through
// `hfv-config --topics`) all take them from here; docs/ARCHITECTURE.md §Topics lists the same.
// Names follow the dVRK's CRTK convention where one fits (PSM1/..., ECM/...); the project's own topics live
// under "hfv/".
#pragma once

#include <hfv/msg/hfvPubSubTypes.h>

#include <ostream>
#include <string>
#include <string_view>
#include <vector>

namespace hfv::dds {

/// QoS classes of configs/dds/hfv_profiles.xml; the profile name is "<clock mode>.<class>".
/// kImage is the sensor class with data-sharing (the camera image only: docs/ARCHITECTURE.md).
enum class QosClass { kSensor, kCommand, kState, kStatus, kImage };

const char* QosClassName(QosClass c);

/// "lockstep.sensor", "realtime.command", ... `clock_mode` is "lockstep" or "realtime".
std::string QosProfileName(const std::string& clock_mode, QosClass c);

/// A topic without its C++ type: what a table, a recorder or a permissions file needs.
struct TopicInfo {
  const char* name;  ///< "PSM1/measured_js"
  const char* type;  ///< the IDL type name, "hfv::msg::JointState" (PST().getName())
  QosClass qos;
};

/// A topic with its fastddsgen PubSubType: Reader<PST> and Writer<PST> take only a Topic<PST>, so an endpoint
/// cannot be created on a topic with another type. Converts to its name (std::string) where a name is wanted.
template <class PST>
struct Topic {
  using PubSubType = PST;
  const char* name;
  const char* type;
  QosClass qos;
  operator std::string() const { return name; }  // NOLINT(google-explicit-constructor): a topic is its name
  constexpr TopicInfo info() const { return {name, type, qos}; }
  friend bool operator==(const std::string& a, const Topic& t) { return a == t.name; }
  friend bool operator==(const Topic& t, const std::string& a) { return a == t.name; }
  friend bool operator!=(const std::string& a, const Topic& t) { return a != t.name; }
  friend bool operator!=(const Topic& t, const std::string& a) { return a != t.name; }
  friend std::string operator+(const std::string& a, const Topic& t) { return a + t.name; }
  friend std::ostream& operator<<(std::ostream& o, const Topic& t) { return o << t.name; }
};

namespace topics {
namespace m = hfv::msg;
// sim ->
inline constexpr Topic<m::ClockPubSubType> kClock{"hfv/clock", "hfv::msg::Clock", QosClass::kStatus};
inline constexpr Topic<m::JointStatePubSubType> kMeasuredJs{"PSM1/measured_js", "hfv::msg::JointState",
                                                            QosClass::kSensor};
/// realtime: PSM1/measured_js once a tick (the joints at the tick's end, with the tick's header), for the services
/// that step once a tick; lockstep has no writer of it (PSM1/measured_js itself is once a tick there)
inline constexpr Topic<m::JointStatePubSubType> kJointStateTick{"hfv/joint_state_tick", "hfv::msg::JointState",
                                                                QosClass::kSensor};
/// The joints a service that steps once a tick reads: PSM1/measured_js in lockstep, hfv/joint_state_tick in realtime.
inline const Topic<m::JointStatePubSubType>& TickJointState(bool lockstep) {
  return lockstep ? kMeasuredJs : kJointStateTick;
}
/// X_RT, the tool tip in the RCM frame
inline constexpr Topic<m::CartesianPosePubSubType> kMeasuredCp{"PSM1/measured_cp", "hfv::msg::CartesianPose",
                                                               QosClass::kSensor};
/// one tick's 1 kHz samples of the true contact wrench
inline constexpr Topic<m::RawWrenchPubSubType> kRawWrench{"PSM1/raw_cf", "hfv::msg::RawWrench", QosClass::kSensor};
inline constexpr Topic<m::CameraImagePubSubType> kImage{"ECM/image_raw", "hfv::msg::CameraImage", QosClass::kImage};
inline constexpr Topic<m::GroundTruthPubSubType> kGroundTruth{"hfv/ground_truth", "hfv::msg::GroundTruth",
                                                              QosClass::kStatus};
inline constexpr Topic<m::SimStatusPubSubType> kSimStatus{"hfv/sim_status", "hfv::msg::SimStatus",
                                                          QosClass::kStatus};
// camera ->
inline constexpr Topic<m::FeaturesPubSubType> kFeatures{"hfv/features", "hfv::msg::Features", QosClass::kSensor};
inline constexpr Topic<m::SpotTargetsPubSubType> kSpotTargets{"hfv/spot_targets", "hfv::msg::SpotTargets",
                                                              QosClass::kState};
// force ->
inline constexpr Topic<m::FilteredWrenchPubSubType> kMeasuredCf{"PSM1/body/measured_cf", "hfv::msg::FilteredWrench",
                                                                QosClass::kSensor};
// supervisor and operator tools -> force
inline constexpr Topic<m::ForceTarePubSubType> kForceTare{"hfv/force_tare", "hfv::msg::ForceTare", QosClass::kState};
// controller ->
/// the target X_RT
inline constexpr Topic<m::CartesianPosePubSubType> kServoCp{"PSM1/servo_cp", "hfv::msg::CartesianPose",
                                                            QosClass::kCommand};
inline constexpr Topic<m::ControlStatusPubSubType> kControlStatus{"hfv/control_status", "hfv::msg::ControlStatus",
                                                                  QosClass::kStatus};
// ik ->
inline constexpr Topic<m::JointCommandPubSubType> kServoJp{"PSM1/servo_jp", "hfv::msg::JointCommand",
                                                           QosClass::kCommand};
inline constexpr Topic<m::IkStatusPubSubType> kIkStatus{"PSM1/ik_status", "hfv::msg::IkStatus", QosClass::kStatus};
// supervisor ->
inline constexpr Topic<m::DirectivePubSubType> kDirective{"hfv/directive", "hfv::msg::Directive",
                                                          QosClass::kCommand};
inline constexpr Topic<m::TaskStatePubSubType> kTaskState{"hfv/task_state", "hfv::msg::TaskState", QosClass::kState};
/// the CRTK alias of hfv/task_state
inline constexpr Topic<m::TaskStatePubSubType> kOperatingState{"PSM1/operating_state", "hfv::msg::TaskState",
                                                               QosClass::kState};
inline constexpr Topic<m::LandmarkColoursPubSubType> kLandmarkColours{"hfv/landmark_colours",
                                                                      "hfv::msg::LandmarkColours", QosClass::kState};
// operator (hfv-monitor, user tools) -> supervisor, sim
inline constexpr Topic<m::OperatorCommandPubSubType> kOperator{"hfv/operator", "hfv::msg::OperatorCommand",
                                                               QosClass::kState};
// every service ->
inline constexpr Topic<m::HeartbeatPubSubType> kHeartbeat{"hfv/heartbeat", "hfv::msg::Heartbeat", QosClass::kStatus};
// sim -> (the endoscope)
/// the ECM's joints: yaw, pitch [rad], insertion [m], roll [rad] in entries 0..3 (4..6 zero)
inline constexpr Topic<m::JointStatePubSubType> kEcmMeasuredJs{"ECM/measured_js", "hfv::msg::JointState",
                                                               QosClass::kSensor};
/// X_EC, the camera in the ECM base frame E (frame_id "E"): FK of the ECM chain with the camera mount
inline constexpr Topic<m::CartesianPosePubSubType> kEcmMeasuredCp{"ECM/measured_cp", "hfv::msg::CartesianPose",
                                                                  QosClass::kSensor};
// an ECM commander (an operator's tool, a test) -> sim
/// the ECM's joint targets for the end of the tick, entries 0..3 as ECM/measured_js (4..6 ignored)
inline constexpr Topic<m::JointCommandPubSubType> kEcmServoJp{"ECM/servo_jp", "hfv::msg::JointCommand",
                                                              QosClass::kCommand};
}  // namespace topics

/// Every topic above, in that order (a new topic is added here too).
inline const std::vector<TopicInfo>& AllTopics() {
  static const std::vector<TopicInfo> all = {
      topics::kClock.info(),          topics::kMeasuredJs.info(),  topics::kJointStateTick.info(),
      topics::kMeasuredCp.info(),
      topics::kRawWrench.info(),      topics::kImage.info(),       topics::kGroundTruth.info(),
      topics::kSimStatus.info(),      topics::kFeatures.info(),    topics::kSpotTargets.info(),
      topics::kMeasuredCf.info(),     topics::kForceTare.info(),   topics::kServoCp.info(),
      topics::kControlStatus.info(),  topics::kServoJp.info(),     topics::kIkStatus.info(),
      topics::kDirective.info(),      topics::kTaskState.info(),   topics::kOperatingState.info(),
      topics::kLandmarkColours.info(), topics::kOperator.info(),   topics::kHeartbeat.info(),
      topics::kEcmMeasuredJs.info(),  topics::kEcmMeasuredCp.info(), topics::kEcmServoJp.info(),
  };
  return all;
}

/// The topic named `name`, or nullptr.
inline const TopicInfo* FindTopic(std::string_view name) {
  for (const TopicInfo& t : AllTopics()) {
    if (name == t.name) return &t;
  }
  return nullptr;
}

}  // namespace hfv::dds
