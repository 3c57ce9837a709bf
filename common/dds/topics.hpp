// Every topic of hfv in one place: name, wire type and QoS class . docs/ARCHITECTURE.md §Topics lists the same.
// Names follow the dVRK's CRTK convention where one fits (PSM1/..., ECM/...); the project's own topics live
// under "hfv/".
#pragma once

#include <string>

namespace hfv::dds {

/// QoS classes of configs/dds/hfv_profiles.xml; the profile name is "<clock mode>.<class>".
/// kImage is the sensor class with data-sharing (the camera image only: docs/ARCHITECTURE.md).
enum class QosClass { kSensor, kCommand, kState, kStatus, kImage };

const char* QosClassName(QosClass c);

/// "lockstep.sensor", "realtime.command", ... `clock_mode` is "lockstep" or "realtime".
std::string QosProfileName(const std::string& clock_mode, QosClass c);

namespace topics {
// sim ->
inline constexpr const char* kClock = "hfv/clock";                       // Clock, status
inline constexpr const char* kMeasuredJs = "PSM1/measured_js";           // JointState, sensor
inline constexpr const char* kMeasuredCp = "PSM1/measured_cp";           // CartesianPose (X_RT), sensor
inline constexpr const char* kRawWrench = "PSM1/raw_cf";                 // RawWrench, sensor
inline constexpr const char* kImage = "ECM/image_raw";                   // CameraImage, image
inline constexpr const char* kGroundTruth = "hfv/ground_truth";          // GroundTruth, status
inline constexpr const char* kSimStatus = "hfv/sim_status";              // SimStatus, status
// camera ->
inline constexpr const char* kFeatures = "hfv/features";                 // Features, sensor
inline constexpr const char* kSpotTargets = "hfv/spot_targets";          // SpotTargets, state
// force ->
inline constexpr const char* kMeasuredCf = "PSM1/body/measured_cf";      // FilteredWrench, sensor
inline constexpr const char* kForceTare = "hfv/force_tare";              // ForceTare (-> force), state
// controller ->
inline constexpr const char* kServoCp = "PSM1/servo_cp";                 // CartesianPose (target X_RT), command
inline constexpr const char* kControlStatus = "hfv/control_status";      // ControlStatus, status
// ik ->
inline constexpr const char* kServoJp = "PSM1/servo_jp";                 // JointCommand, command
inline constexpr const char* kIkStatus = "PSM1/ik_status";               // IkStatus, status
// supervisor ->
inline constexpr const char* kDirective = "hfv/directive";               // Directive, command
inline constexpr const char* kTaskState = "hfv/task_state";              // TaskState, state
inline constexpr const char* kOperatingState = "PSM1/operating_state";   // TaskState (CRTK alias), state
inline constexpr const char* kLandmarkColours = "hfv/landmark_colours";  // LandmarkColours, state
// operator (hfv-monitor pub, user tools) ->
inline constexpr const char* kOperator = "hfv/operator";                 // OperatorCommand (-> supervisor), state
// every service ->
inline constexpr const char* kHeartbeat = "hfv/heartbeat";               // Heartbeat, status
}  // namespace topics

}  // namespace hfv::dds
