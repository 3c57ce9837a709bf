// Serial chains described by modified Denavit-Hartenberg parameters (Craig's convention), with an
// immutable model, a preallocated data struct, forward kinematics of every link frame and of the tool
// frame, the geometric Jacobian at the tool frame, and joint-limit helpers.
//
// Convention (Craig, "Introduction to Robotics", modified DH): the pose of link frame i in frame i-1 is
//   X_{i-1,i} = RotX(alpha_i) TransX(a_i) RotZ(theta_i) TransZ(d_i)
// with theta_i = q_i + offset_i, d_i = d_m for a revolute joint and d_i = q_i + offset_i, theta_i = theta_rad
// for a prismatic one (theta_rad is 0 for the dVRK). Joint i moves about / along the z axis of link frame i.
// Frame 0 is the chain's base B (for the PSM: the RCM frame R; for the ECM: the ECM's RCM). The tool frame
// T is fixed on the last link frame N: X_BT = X_BN * X_NT.
//
// Units: angles in rad, lengths in m, revolute joint values in rad, prismatic in m; velocity caps in rad/s
// or m/s by joint type.
//
// Real-time safety: constructing a ChainModel or ChainData allocates and may throw. ForwardKinematics,
// ComputeJacobian, WithinLimits and ClampToLimits allocate nothing, never throw, and report bad input
// through their return value.
#pragma once

#include <Eigen/Core>
#include <array>
#include <string>
#include <vector>

#include "frames/frames.hpp"

namespace hfv::kinematics {

/// Largest number of joints of a chain. Joint-space vectors and Jacobians have this as their compile-time
/// maximum size, so they live on the stack / inline and never allocate.
inline constexpr int kMaxJoints = 8;

/// Joint-space vector: size N at run time, storage for kMaxJoints inline (resizing up to that never
/// allocates). Functions take joint vectors as Eigen::Ref, so an Eigen::VectorXd works as well.
using JointVector = Eigen::Matrix<double, Eigen::Dynamic, 1, Eigen::ColMajor, kMaxJoints, 1>;
/// 6 x N geometric Jacobian, rows (v, w), inline storage.
using Jacobian = Eigen::Matrix<double, 6, Eigen::Dynamic, Eigen::ColMajor, 6, kMaxJoints>;

using JointRef = Eigen::Ref<const Eigen::VectorXd>;
using JointOut = Eigen::Ref<Eigen::VectorXd>;

enum class JointType { kRevolute, kPrismatic };

/// One row of a modified-DH table. A plain struct on purpose: the config library fills it from the
/// protobuf config, the factories in dvrk_models.hpp fill it with docs/METHOD.md §Facts's defaults.
struct DhJoint {
  std::string name;
  JointType type = JointType::kRevolute;
  double alpha_rad = 0.0;  ///< twist about x_{i-1}
  double a_m = 0.0;        ///< distance along x_{i-1}
  double theta_rad = 0.0;  ///< fixed part of theta for a prismatic joint (unused for a revolute one)
  double d_m = 0.0;        ///< fixed part of d for a revolute joint (unused for a prismatic one)
  double offset = 0.0;     ///< added to the joint value: rad (revolute) or m (prismatic)
  double lower = 0.0;      ///< joint limit in joint-value units (offset not included)
  double upper = 0.0;
  double velocity_max = 0.0;  ///< cap on |dq/dt|: rad/s (revolute) or m/s (prismatic), > 0
};

/// A gripper jaw that is not part of the kinematic chain (the PSM's jaw opening angle): limits only.
struct JawParameters {
  bool present = false;
  std::string name;
  double lower_rad = 0.0;
  double upper_rad = 0.0;
  double velocity_max_rad_s = 0.0;
};

/// Everything that defines a chain. X_NT: the fixed tool frame T (PSM: tool tip; ECM: camera) on the last
/// link frame N.
struct ChainParameters {
  std::string name;
  std::vector<DhJoint> joints;
  frames::Pose X_NT = frames::Pose::Identity();
  JawParameters jaw;
};

/// Immutable, validated chain model. Construction throws std::invalid_argument naming the chain, the joint
/// and the field, with the actual and the expected value.
class ChainModel {
 public:
  explicit ChainModel(ChainParameters parameters);

  const std::string& Name() const { return parameters_.name; }
  int NumJoints() const { return num_joints_; }
  const DhJoint& Joint(int i) const { return parameters_.joints[static_cast<size_t>(i)]; }
  const frames::Pose& ToolTransform() const { return parameters_.X_NT; }
  const JawParameters& Jaw() const { return parameters_.jaw; }
  const ChainParameters& Parameters() const { return parameters_; }

  /// Limits and velocity caps as joint vectors (size N), in joint-value units.
  const JointVector& LowerLimits() const { return lower_; }
  const JointVector& UpperLimits() const { return upper_; }
  const JointVector& VelocityLimits() const { return velocity_max_; }

  /// Index of the joint with that name, or -1.
  int JointIndex(const std::string& name) const;

 private:
  ChainParameters parameters_;
  int num_joints_ = 0;
  JointVector lower_;
  JointVector upper_;
  JointVector velocity_max_;
};

/// Result of a kinematics call. On anything but kOk the data struct is left as it was.
enum class KinematicsStatus {
  kOk,
  kWrongSize,  ///< q.size() != model.NumJoints()
  kNonFinite,  ///< q holds a NaN or an infinity
};
const char* ToString(KinematicsStatus status);

/// Preallocated results of the kinematics functions for one model. Holds no reference to the model.
struct ChainData {
  explicit ChainData(const ChainModel& model);

  int num_joints = 0;
  /// X_BL[i]: pose of link frame i+1 (the frame of joint i+1, 0-based index i) in the base. Entries
  /// >= num_joints are unused.
  std::array<frames::Pose, kMaxJoints> X_BL;
  frames::Pose X_BT = frames::Pose::Identity();  ///< tool frame in the base
  /// Geometric Jacobian at the tool frame's origin, base axes, 6 x N: (v_T, w) = J_T qdot.
  Jacobian J_T;
};

/// Pose of link frame i in frame i-1 for joint value q (rad or m). Real-time safe.
frames::Pose DhTransform(const DhJoint& joint, double q);

/// Forward kinematics: fills data.X_BL (all link frames) and data.X_BT. Real-time safe.
KinematicsStatus ForwardKinematics(const ChainModel& model, const JointRef& q, ChainData& data);

/// Forward kinematics and the geometric Jacobian data.J_T: column j is (z_j x (p_T - p_j), z_j) for a
/// revolute joint and (z_j, 0) for a prismatic one, base axes. Real-time safe.
KinematicsStatus ComputeJacobian(const ChainModel& model, const JointRef& q, ChainData& data);

/// True when q has size N, is finite, and lower - tol <= q <= upper + tol for every joint. Real-time safe.
bool WithinLimits(const ChainModel& model, const JointRef& q, double tol = 0.0);

/// Clamps q into [lower, upper] joint by joint; returns true when some value changed. NaN entries are
/// left as they are (check finiteness first). Precondition: q.size() == N (otherwise returns false and
/// does nothing). Real-time safe.
bool ClampToLimits(const ChainModel& model, JointOut q);

}  // namespace hfv::kinematics
