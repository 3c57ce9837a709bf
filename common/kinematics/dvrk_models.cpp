#include "kinematics/dvrk_models.hpp"

#include <cmath>

namespace hfv::kinematics {
namespace {

constexpr double kPi = M_PI;

DhJoint Revolute(const char* name, double alpha_rad, double a_m, double d_m, double offset_rad, double lower_rad,
                 double upper_rad, double velocity_max_rad_s) {
  DhJoint j;
  j.name = name;
  j.type = JointType::kRevolute;
  j.alpha_rad = alpha_rad;
  j.a_m = a_m;
  j.d_m = d_m;
  j.offset = offset_rad;
  j.lower = lower_rad;
  j.upper = upper_rad;
  j.velocity_max = velocity_max_rad_s;
  return j;
}

DhJoint Prismatic(const char* name, double alpha_rad, double a_m, double offset_m, double lower_m, double upper_m,
                  double velocity_max_m_s) {
  DhJoint j;
  j.name = name;
  j.type = JointType::kPrismatic;
  j.alpha_rad = alpha_rad;
  j.a_m = a_m;
  j.offset = offset_m;
  j.lower = lower_m;
  j.upper = upper_m;
  j.velocity_max = velocity_max_m_s;
  return j;
}

double Deg(double deg) { return deg * kPi / 180.0; }

}  // namespace

ChainParameters PsmClassicLndParameters() {
  constexpr double kRevoluteCap_rad_s = 5.0;
  constexpr double kInsertionCap_m_s = 0.4;
  ChainParameters p;
  p.name = "psm_classic_lnd";
  p.joints = {
      Revolute("outer_yaw", kPi / 2, 0.0, 0.0, kPi / 2, -kPi / 2, kPi / 2, kRevoluteCap_rad_s),
      Revolute("outer_pitch", -kPi / 2, 0.0, 0.0, -kPi / 2, -0.925, 0.925, kRevoluteCap_rad_s),
      Prismatic("outer_insertion", kPi / 2, 0.0, -0.4318, 0.0, 0.240, kInsertionCap_m_s),
      Revolute("outer_roll", 0.0, 0.0, 0.4162, 0.0, -4.538, 4.538, kRevoluteCap_rad_s),
      Revolute("outer_wrist_pitch", -kPi / 2, 0.0, 0.0, -kPi / 2, -1.396, 1.396, kRevoluteCap_rad_s),
      Revolute("outer_wrist_yaw", -kPi / 2, 0.0091, 0.0, -kPi / 2, -1.396, 1.396, kRevoluteCap_rad_s),
  };
  frames::Mat3 R_6T;
  R_6T << 0.0, -1.0, 0.0, 0.0, 0.0, 1.0, -1.0, 0.0, 0.0;
  p.X_NT = frames::Pose::Identity();
  p.X_NT.linear() = R_6T;
  p.X_NT.translation() = R_6T * frames::Vec3(0.0, 0.0, 0.0102);  // jaw length along the tip's z
  p.jaw.present = true;
  p.jaw.name = "jaw";
  p.jaw.lower_rad = -0.349;
  p.jaw.upper_rad = 1.396;
  p.jaw.velocity_max_rad_s = kRevoluteCap_rad_s;
  return p;
}

ChainParameters EcmClassicParameters(const frames::Pose& X_4C) {
  constexpr double kRevoluteCap_rad_s = 1.0;
  constexpr double kInsertionCap_m_s = 0.2;
  ChainParameters p;
  p.name = "ecm_classic";
  p.joints = {
      Revolute("yaw", kPi / 2, 0.0, 0.0, kPi / 2, Deg(-90.0), Deg(90.0), kRevoluteCap_rad_s),
      Revolute("pitch", -kPi / 2, 0.0, 0.0, -kPi / 2, Deg(-44.0), Deg(65.0), kRevoluteCap_rad_s),
      Prismatic("insertion", kPi / 2, 0.0, -0.3822, 0.0, 0.255, kInsertionCap_m_s),
      Revolute("roll", 0.0, 0.0, 0.3829, 0.0, Deg(-88.0), Deg(88.0), kRevoluteCap_rad_s),
  };
  p.X_NT = X_4C;
  return p;
}

}  // namespace hfv::kinematics
