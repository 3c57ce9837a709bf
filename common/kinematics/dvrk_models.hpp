// Default dVRK tables (docs/METHOD.md §Facts): the PSM "classic" arm with the Large Needle Driver (400006) and its
// tool-tip transform, and the ECM "classic" arm with a camera mount on its last frame. Used by tests and as
// defaults; deployments fill ChainParameters from the config instead.
//
// Not real-time safe (they build std::vector / std::string); call them at configure time.
#pragma once

#include "kinematics/dh_chain.hpp"

namespace hfv::kinematics {

/// Time of one lockstep tick of the default clock: 33 physics steps of 1 ms (docs/METHOD.md §Tick).
inline constexpr double kDefaultTick_s = 0.033;

/// PSM classic + Large Needle Driver: 6 joints (outer_yaw, outer_pitch, outer_insertion, outer_roll,
/// outer_wrist_pitch, outer_wrist_yaw), base = RCM frame R, tool frame = tool tip T
/// (X_6T: rotation [[0,-1,0],[0,0,1],[-1,0,0]], then 0.0102 m along the tip's z), jaw limits
/// -0.349 .. 1.396 rad. Velocity caps: 5 rad/s for the revolute joints and 0.4 m/s for the insertion, the top
/// of the range dVRK simulators use (docs/METHOD.md §Facts), i.e. about 0.17 rad and 13 mm per 33 ms tick.
ChainParameters PsmClassicLndParameters();

/// ECM classic: 4 joints (yaw, pitch, insertion, roll), base = the ECM's RCM frame E, tool frame = camera C
/// with X_4C = camera_mount (the fixed pose of the camera frame on link frame 4; identity puts the camera at
/// the end of the shaft, its z along the shaft, out of the tip). Velocity caps (the
/// bottom of the dVRK simulators' range in docs/METHOD.md §Facts: an endoscope moves slowly): 1 rad/s and 0.2 m/s.
ChainParameters EcmClassicParameters(const frames::Pose& X_4C = frames::Pose::Identity());

}  // namespace hfv::kinematics
