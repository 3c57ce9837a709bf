#include "kinematics/dh_chain.hpp"

#include <cmath>
#include <set>
#include <sstream>
#include <stdexcept>
#include <utility>

namespace hfv::kinematics {
namespace {

[[noreturn]] void Fail(const ChainParameters& p, const std::string& what) {
  std::ostringstream os;
  os << "ChainModel '" << p.name << "': " << what;
  throw std::invalid_argument(os.str());
}

std::string JointLabel(size_t i, const DhJoint& j) {
  std::ostringstream os;
  os << "joint " << (i + 1) << " '" << j.name << "'";
  return os.str();
}

void RequireFinite(const ChainParameters& p, const std::string& label, const char* field, double value) {
  if (!std::isfinite(value)) {
    std::ostringstream os;
    os << label << ": " << field << " is " << value << ", expected a finite number";
    Fail(p, os.str());
  }
}

void Validate(const ChainParameters& p) {
  if (p.name.empty()) {
    throw std::invalid_argument("ChainModel: name is empty, expected a chain name");
  }
  const size_t n = p.joints.size();
  if (n < 1 || n > static_cast<size_t>(kMaxJoints)) {
    std::ostringstream os;
    os << "joints: " << n << " joints, expected 1.." << kMaxJoints;
    Fail(p, os.str());
  }
  std::set<std::string> names;
  for (size_t i = 0; i < n; ++i) {
    const DhJoint& j = p.joints[i];
    const std::string label = JointLabel(i, j);
    if (j.name.empty()) Fail(p, label + ": name is empty, expected a joint name");
    if (!names.insert(j.name).second) Fail(p, label + ": name is used by an earlier joint, expected unique names");
    if (j.type != JointType::kRevolute && j.type != JointType::kPrismatic) {
      std::ostringstream os;
      os << label << ": type is " << static_cast<int>(j.type) << ", expected revolute or prismatic";
      Fail(p, os.str());
    }
    RequireFinite(p, label, "alpha_rad", j.alpha_rad);
    RequireFinite(p, label, "a_m", j.a_m);
    RequireFinite(p, label, "theta_rad", j.theta_rad);
    RequireFinite(p, label, "d_m", j.d_m);
    RequireFinite(p, label, "offset", j.offset);
    RequireFinite(p, label, "lower", j.lower);
    RequireFinite(p, label, "upper", j.upper);
    RequireFinite(p, label, "velocity_max", j.velocity_max);
    if (!(j.lower < j.upper)) {
      std::ostringstream os;
      os << label << ": lower is " << j.lower << " and upper is " << j.upper << ", expected lower < upper";
      Fail(p, os.str());
    }
    if (!(j.velocity_max > 0.0)) {
      std::ostringstream os;
      os << label << ": velocity_max is " << j.velocity_max << ", expected > 0";
      Fail(p, os.str());
    }
  }
  if (!frames::IsValidPose(p.X_NT, 1e-6)) {
    Fail(p, "X_NT (tool transform) is not a finite rigid transform with an orthonormal rotation (tol 1e-6)");
  }
  if (p.jaw.present) {
    const JawParameters& jaw = p.jaw;
    const std::string label = "jaw '" + jaw.name + "'";
    if (jaw.name.empty()) Fail(p, "jaw: name is empty, expected a joint name");
    RequireFinite(p, label, "lower_rad", jaw.lower_rad);
    RequireFinite(p, label, "upper_rad", jaw.upper_rad);
    RequireFinite(p, label, "velocity_max_rad_s", jaw.velocity_max_rad_s);
    if (!(jaw.lower_rad < jaw.upper_rad)) {
      std::ostringstream os;
      os << label << ": lower_rad is " << jaw.lower_rad << " and upper_rad is " << jaw.upper_rad
         << ", expected lower_rad < upper_rad";
      Fail(p, os.str());
    }
    if (!(jaw.velocity_max_rad_s > 0.0)) {
      std::ostringstream os;
      os << label << ": velocity_max_rad_s is " << jaw.velocity_max_rad_s << ", expected > 0";
      Fail(p, os.str());
    }
  }
}

KinematicsStatus CheckInput(const ChainModel& model, const JointRef& q) {
  if (q.size() != model.NumJoints()) return KinematicsStatus::kWrongSize;
  if (!q.allFinite()) return KinematicsStatus::kNonFinite;
  return KinematicsStatus::kOk;
}

}  // namespace

ChainModel::ChainModel(ChainParameters parameters) : parameters_(std::move(parameters)) {
  Validate(parameters_);
  // Re-orthonormalise the tool rotation so that products of poses stay rigid to machine precision.
  Eigen::Quaterniond q_NT(parameters_.X_NT.linear());
  parameters_.X_NT.linear() = q_NT.normalized().toRotationMatrix();
  num_joints_ = static_cast<int>(parameters_.joints.size());
  lower_.resize(num_joints_);
  upper_.resize(num_joints_);
  velocity_max_.resize(num_joints_);
  for (int i = 0; i < num_joints_; ++i) {
    lower_[i] = Joint(i).lower;
    upper_[i] = Joint(i).upper;
    velocity_max_[i] = Joint(i).velocity_max;
  }
}

int ChainModel::JointIndex(const std::string& name) const {
  for (int i = 0; i < num_joints_; ++i) {
    if (Joint(i).name == name) return i;
  }
  return -1;
}

const char* ToString(KinematicsStatus status) {
  switch (status) {
    case KinematicsStatus::kOk:
      return "ok";
    case KinematicsStatus::kWrongSize:
      return "wrong size";
    case KinematicsStatus::kNonFinite:
      return "non-finite joint value";
  }
  return "unknown";
}

ChainData::ChainData(const ChainModel& model) : num_joints(model.NumJoints()) {
  X_BL.fill(frames::Pose::Identity());
  J_T.setZero(6, num_joints);
}

frames::Pose DhTransform(const DhJoint& joint, double q) {
  double theta = joint.theta_rad;
  double d = joint.d_m;
  if (joint.type == JointType::kRevolute) {
    theta = q + joint.offset;
  } else {
    d = q + joint.offset;
  }
  const double ca = std::cos(joint.alpha_rad);
  const double sa = std::sin(joint.alpha_rad);
  const double ct = std::cos(theta);
  const double st = std::sin(theta);
  frames::Pose X = frames::Pose::Identity();
  // RotX(alpha) TransX(a) RotZ(theta) TransZ(d), multiplied out.
  X.linear() << ct, -st, 0.0, st * ca, ct * ca, -sa, st * sa, ct * sa, ca;
  X.translation() << joint.a_m, -sa * d, ca * d;
  return X;
}

KinematicsStatus ForwardKinematics(const ChainModel& model, const JointRef& q, ChainData& data) {
  const KinematicsStatus status = CheckInput(model, q);
  if (status != KinematicsStatus::kOk) return status;
  frames::Pose X_B_prev = frames::Pose::Identity();
  for (int i = 0; i < model.NumJoints(); ++i) {
    data.X_BL[static_cast<size_t>(i)] = X_B_prev * DhTransform(model.Joint(i), q[i]);
    X_B_prev = data.X_BL[static_cast<size_t>(i)];
  }
  data.X_BT = X_B_prev * model.ToolTransform();
  return KinematicsStatus::kOk;
}

KinematicsStatus ComputeJacobian(const ChainModel& model, const JointRef& q, ChainData& data) {
  const KinematicsStatus status = ForwardKinematics(model, q, data);
  if (status != KinematicsStatus::kOk) return status;
  const frames::Vec3 p_BT = data.X_BT.translation();
  data.J_T.resize(6, model.NumJoints());
  for (int i = 0; i < model.NumJoints(); ++i) {
    const frames::Pose& X_BLi = data.X_BL[static_cast<size_t>(i)];
    const frames::Vec3 z_B = X_BLi.linear().col(2);
    if (model.Joint(i).type == JointType::kRevolute) {
      data.J_T.col(i).head<3>() = z_B.cross(p_BT - X_BLi.translation());
      data.J_T.col(i).tail<3>() = z_B;
    } else {
      data.J_T.col(i).head<3>() = z_B;
      data.J_T.col(i).tail<3>().setZero();
    }
  }
  return KinematicsStatus::kOk;
}

bool WithinLimits(const ChainModel& model, const JointRef& q, double tol) {
  if (CheckInput(model, q) != KinematicsStatus::kOk) return false;
  for (int i = 0; i < model.NumJoints(); ++i) {
    if (q[i] < model.LowerLimits()[i] - tol || q[i] > model.UpperLimits()[i] + tol) return false;
  }
  return true;
}

bool ClampToLimits(const ChainModel& model, JointOut q) {
  if (q.size() != model.NumJoints()) return false;
  bool changed = false;
  for (int i = 0; i < model.NumJoints(); ++i) {
    if (q[i] < model.LowerLimits()[i]) {
      q[i] = model.LowerLimits()[i];
      changed = true;
    } else if (q[i] > model.UpperLimits()[i]) {
      q[i] = model.UpperLimits()[i];
      changed = true;
    }
  }
  return changed;
}

}  // namespace hfv::kinematics
