#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <stdexcept>
#include <string>

#include "kinematics/dh_chain.hpp"
#include "kinematics/dvrk_models.hpp"
#include "kinematics/sampling.hpp"

namespace hfv::kinematics {
namespace {

using frames::Mat3;
using frames::Pose;
using frames::Vec3;

// docs/METHOD.md §Facts: r = q3 - 0.0156 m is the distance from the RCM to the wrist point, 0.0193 m more to the tip.
constexpr double kWristFromRcmAtZero_m = 0.4318 - 0.4162;
constexpr double kTipBeyondWrist_m = 0.0091 + 0.0102;

JointVector Q(std::initializer_list<double> values) {
  JointVector q(static_cast<Eigen::Index>(values.size()));
  Eigen::Index i = 0;
  for (double v : values) q[i++] = v;
  return q;
}

// Shaft direction in the RCM frame for yaw q1 and pitch q2 (docs/METHOD.md §Facts's closed form).
Vec3 ShaftDirection(double q1, double q2) {
  return Vec3(std::sin(q1) * std::cos(q2), -std::sin(q2), -std::cos(q1) * std::cos(q2));
}

JointVector RandomWithinLimits(const ChainModel& model, std::mt19937& rng, double min_insertion_m) {
  return kinematics::SampleWithinLimits(model, rng, min_insertion_m);
}

class PsmTest : public ::testing::Test {
 protected:
  ChainModel model{PsmClassicLndParameters()};
  ChainData data{model};
};

TEST_F(PsmTest, TableShape) {
  ASSERT_EQ(model.NumJoints(), 6);
  EXPECT_EQ(model.Joint(2).name, "outer_insertion");
  EXPECT_EQ(model.Joint(2).type, JointType::kPrismatic);
  EXPECT_EQ(model.JointIndex("outer_wrist_yaw"), 5);
  EXPECT_EQ(model.JointIndex("nope"), -1);
  EXPECT_TRUE(model.Jaw().present);
  // One 33 ms tick at the caps: about 0.17 rad per revolute joint and 13 mm of insertion.
  EXPECT_NEAR(model.VelocityLimits()[0] * kDefaultTick_s, 0.17, 0.01);
  EXPECT_NEAR(model.VelocityLimits()[2] * kDefaultTick_s, 0.013, 0.001);
}

// docs/METHOD.md §Facts, first check point: tip at (0, 0, -0.1237) m pointing along -z, rotation
// [[0,1,0],[1,0,0],[0,0,-1]].
TEST_F(PsmTest, CheckPointAtZeroWrist) {
  ASSERT_EQ(ForwardKinematics(model, Q({0, 0, 0.12, 0, 0, 0}), data), KinematicsStatus::kOk);
  EXPECT_LT((data.X_BT.translation() - Vec3(0.0, 0.0, -0.1237)).norm(), 1e-12);
  Mat3 R_expected;
  R_expected << 0, 1, 0, 1, 0, 0, 0, 0, -1;
  EXPECT_LT((data.X_BT.linear() - R_expected).cwiseAbs().maxCoeff(), 1e-12) << data.X_BT.linear();
  EXPECT_LT((data.X_BT.linear().col(2) - Vec3(0, 0, -1)).norm(), 1e-12);
}

// docs/METHOD.md §Facts, second check point (printed to 5 decimals), and the closed form of the first three joints.
TEST_F(PsmTest, CheckPointYawPitch) {
  const double q1 = 0.2, q2 = -0.1, q3 = 0.12;
  ASSERT_EQ(ForwardKinematics(model, Q({q1, q2, q3, 0, 0, 0}), data), KinematicsStatus::kOk);
  const Vec3 p = data.X_BT.translation();
  EXPECT_LT((p - Vec3(0.02445, 0.01235, -0.12063)).cwiseAbs().maxCoeff(), 5e-6) << p.transpose();
  const Vec3 u = ShaftDirection(q1, q2);
  const double r = q3 - kWristFromRcmAtZero_m;
  EXPECT_LT((p - (r + kTipBeyondWrist_m) * u).norm(), 1e-12);
  EXPECT_LT((data.X_BT.linear().col(2) - u).norm(), 1e-12);  // tool axis along the shaft
}

// Every link frame: the roll and wrist-pitch frames sit on the wrist point r u; the tip is 0.0193 m further.
TEST_F(PsmTest, LinkFramesFollowClosedFormWithStraightWrist) {
  std::mt19937 rng(11);
  for (int k = 0; k < 100; ++k) {
    JointVector q = RandomWithinLimits(model, rng, 0.03);
    q.tail<3>().setZero();
    ASSERT_EQ(ForwardKinematics(model, q, data), KinematicsStatus::kOk);
    const Vec3 u = ShaftDirection(q[0], q[1]);
    const double r = q[2] - kWristFromRcmAtZero_m;
    EXPECT_LT(data.X_BL[0].translation().norm(), 1e-15);  // yaw and pitch frames at the RCM
    EXPECT_LT(data.X_BL[1].translation().norm(), 1e-15);
    EXPECT_LT((data.X_BL[2].translation() - (q[2] - 0.4318) * u).norm(), 1e-12);
    EXPECT_LT((data.X_BL[3].translation() - r * u).norm(), 1e-12);
    EXPECT_LT((data.X_BL[4].translation() - r * u).norm(), 1e-12);
    EXPECT_LT((data.X_BL[2].linear().col(2) - u).norm(), 1e-12);  // insertion axis along the shaft
    EXPECT_LT((data.X_BT.translation() - (r + kTipBeyondWrist_m) * u).norm(), 1e-12);
  }
}

// A rigid wrist: the tip is 0.0091 m along x5 and then 0.0102 m along the tip's z (both normal to the yaw
// axis) from the wrist point, so with |q6| < pi/2 its distance lies in [sqrt(0.0091^2 + 0.0102^2), 0.0193] m.
TEST_F(PsmTest, WristIsRigid) {
  std::mt19937 rng(12);
  for (int k = 0; k < 200; ++k) {
    const JointVector q = RandomWithinLimits(model, rng, 0.03);
    ASSERT_EQ(ForwardKinematics(model, q, data), KinematicsStatus::kOk);
    const double wrist_to_tip_m = (data.X_BT.translation() - data.X_BL[4].translation()).norm();
    EXPECT_LE(wrist_to_tip_m, kTipBeyondWrist_m + 1e-12);
    EXPECT_GE(wrist_to_tip_m, std::hypot(0.0091, 0.0102) - 1e-12);
    EXPECT_TRUE(frames::IsValidPose(data.X_BT, 1e-12));
  }
}

// The geometric Jacobian equals a central finite difference of FK: linear part from the tip position,
// angular part from LogSO3(R(q + h e_j) R(q - h e_j)^T) / 2h (base axes).
TEST_F(PsmTest, JacobianMatchesFiniteDifference) {
  std::mt19937 rng(13);
  ChainData plus(model), minus(model);
  constexpr double h = 1e-6;
  double worst = 0.0;
  for (int k = 0; k < 1000; ++k) {
    const JointVector q = RandomWithinLimits(model, rng, 0.03);
    ASSERT_EQ(ComputeJacobian(model, q, data), KinematicsStatus::kOk);
    ASSERT_EQ(data.J_T.cols(), 6);
    Jacobian J_fd(6, model.NumJoints());
    for (int j = 0; j < model.NumJoints(); ++j) {
      JointVector qp = q, qm = q;
      qp[j] += h;
      qm[j] -= h;
      ForwardKinematics(model, qp, plus);
      ForwardKinematics(model, qm, minus);
      J_fd.col(j).head<3>() = (plus.X_BT.translation() - minus.X_BT.translation()) / (2 * h);
      J_fd.col(j).tail<3>() = frames::LogSO3(plus.X_BT.linear() * minus.X_BT.linear().transpose()) / (2 * h);
    }
    const double err = (data.J_T - J_fd).cwiseAbs().maxCoeff();
    worst = std::max(worst, err);
    ASSERT_LT(err, 1e-6) << "q = " << q.transpose() << "\nJ =\n" << data.J_T << "\nJ_fd =\n" << J_fd;
  }
  std::printf("[ info ] Jacobian vs central FD, 1000 configurations: max |error| = %.3g\n", worst);
}

// docs/METHOD.md §Facts: the Jacobian is singular at q3 = 0.0156 m (wrist pitch axis through the RCM), not above 0.03 m.
TEST_F(PsmTest, SingularAtWristThroughRcm) {
  ASSERT_EQ(ComputeJacobian(model, Q({0.3, -0.2, kWristFromRcmAtZero_m, 0.4, 0.3, -0.2}), data),
            KinematicsStatus::kOk);
  Eigen::JacobiSVD<Jacobian> svd_singular(data.J_T);
  EXPECT_LT(svd_singular.singularValues().minCoeff(), 1e-12);
  ASSERT_EQ(ComputeJacobian(model, Q({0.3, -0.2, 0.03, 0.4, 0.3, -0.2}), data), KinematicsStatus::kOk);
  Eigen::JacobiSVD<Jacobian> svd_regular(data.J_T);
  EXPECT_GT(svd_regular.singularValues().minCoeff(), 1e-3);
}

TEST_F(PsmTest, BadInputReturnsStatusAndLeavesDataAlone) {
  ASSERT_EQ(ComputeJacobian(model, Q({0, 0, 0.12, 0, 0, 0}), data), KinematicsStatus::kOk);
  const Pose before = data.X_BT;
  EXPECT_EQ(ForwardKinematics(model, Q({0, 0, 0.12}), data), KinematicsStatus::kWrongSize);
  EXPECT_EQ(ComputeJacobian(model, Q({0, std::nan(""), 0.12, 0, 0, 0}), data), KinematicsStatus::kNonFinite);
  EXPECT_EQ(ForwardKinematics(model, Q({0, 0, INFINITY, 0, 0, 0}), data), KinematicsStatus::kNonFinite);
  EXPECT_TRUE(data.X_BT.isApprox(before, 0.0));
  EXPECT_STREQ(ToString(KinematicsStatus::kNonFinite), "non-finite joint value");
}

TEST_F(PsmTest, LimitsHelpers) {
  JointVector q = Q({0, 0, 0.12, 0, 0, 0});
  EXPECT_TRUE(WithinLimits(model, q));
  q[2] = 0.25;
  q[4] = -1.5;
  EXPECT_FALSE(WithinLimits(model, q));
  EXPECT_TRUE(WithinLimits(model, q, 0.2));
  EXPECT_TRUE(ClampToLimits(model, q));
  EXPECT_DOUBLE_EQ(q[2], 0.240);
  EXPECT_DOUBLE_EQ(q[4], -1.396);
  EXPECT_TRUE(WithinLimits(model, q));
  EXPECT_FALSE(ClampToLimits(model, q));
  EXPECT_FALSE(WithinLimits(model, Q({0, 0, 0.1})));
  EXPECT_FALSE(WithinLimits(model, Q({0, 0, std::nan(""), 0, 0, 0})));
  Eigen::VectorXd q_heap = Eigen::VectorXd::Zero(6);  // Eigen::VectorXd works through Eigen::Ref too
  q_heap[0] = 3.0;
  EXPECT_TRUE(ClampToLimits(model, q_heap));
  EXPECT_DOUBLE_EQ(q_heap[0], M_PI / 2);
}

// Construction validates the table and names what is wrong.
void ExpectInvalid(const ChainParameters& p, const std::string& fragment) {
  try {
    ChainModel model(p);
    ADD_FAILURE() << "no exception, expected one mentioning '" << fragment << "'";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
  }
}

TEST(ChainModelValidation, NamesJointFieldAndValues) {
  ChainParameters p = PsmClassicLndParameters();
  p.joints[2].lower = 0.3;
  ExpectInvalid(p, "joint 3 'outer_insertion': lower is 0.3 and upper is 0.24, expected lower < upper");

  p = PsmClassicLndParameters();
  p.joints[0].alpha_rad = std::nan("");
  ExpectInvalid(p, "joint 1 'outer_yaw': alpha_rad is nan, expected a finite number");

  p = PsmClassicLndParameters();
  p.joints[4].velocity_max = 0.0;
  ExpectInvalid(p, "joint 5 'outer_wrist_pitch': velocity_max is 0, expected > 0");

  p = PsmClassicLndParameters();
  p.joints[5].name = "outer_roll";
  ExpectInvalid(p, "joint 6 'outer_roll': name is used by an earlier joint");

  p = PsmClassicLndParameters();
  p.joints.clear();
  ExpectInvalid(p, "joints: 0 joints, expected 1..8");

  p = PsmClassicLndParameters();
  p.joints.resize(9, p.joints[0]);
  ExpectInvalid(p, "joints: 9 joints, expected 1..8");

  p = PsmClassicLndParameters();
  p.X_NT.linear() *= 1.1;
  ExpectInvalid(p, "X_NT (tool transform)");

  p = PsmClassicLndParameters();
  p.jaw.upper_rad = -1.0;
  ExpectInvalid(p, "jaw 'jaw': lower_rad is -0.349 and upper_rad is -1, expected lower_rad < upper_rad");

  p = PsmClassicLndParameters();
  p.name.clear();
  ExpectInvalid(p, "name is empty");
}

// ECM at zero joints (what "sensible" means here): the camera sits on the shaft axis 0.7 mm beyond the RCM
// (0.3829 - 0.3822 m; insertion 0) and looks straight down the shaft along the base's -z, with a proper
// rotation whose x axis is the base's -y and y the base's -x (roll 0, identity mount). With insertion and
// yaw/pitch it follows the PSM's closed form: camera at (q3 + 0.0007 m) u, optical axis u.
TEST(Ecm, CameraPoseAtZeroAndClosedForm) {
  const ChainModel model(EcmClassicParameters());
  ChainData data(model);
  ASSERT_EQ(model.NumJoints(), 4);
  ASSERT_EQ(ForwardKinematics(model, Q({0, 0, 0, 0}), data), KinematicsStatus::kOk);
  const Pose& X_EC = data.X_BT;
  EXPECT_LT((X_EC.translation() - Vec3(0, 0, -0.0007)).norm(), 1e-12) << X_EC.translation().transpose();
  EXPECT_LT((X_EC.linear().col(2) - Vec3(0, 0, -1)).norm(), 1e-12);
  EXPECT_LT((X_EC.linear().col(0) - Vec3(0, -1, 0)).norm(), 1e-12) << X_EC.linear();
  EXPECT_LT((X_EC.linear().col(1) - Vec3(-1, 0, 0)).norm(), 1e-12);
  EXPECT_TRUE(frames::IsValidPose(X_EC, 1e-12));
  EXPECT_NEAR(X_EC.linear().determinant(), 1.0, 1e-12);

  std::mt19937 rng(21);
  for (int k = 0; k < 100; ++k) {
    JointVector q = RandomWithinLimits(model, rng, 0.0);
    ASSERT_EQ(ForwardKinematics(model, q, data), KinematicsStatus::kOk);
    const Vec3 u = ShaftDirection(q[0], q[1]);
    EXPECT_LT((data.X_BT.translation() - (q[2] + 0.0007) * u).norm(), 1e-12);
    EXPECT_LT((data.X_BT.linear().col(2) - u).norm(), 1e-12);
  }
}

// A camera mount on link 4 is applied as X_EC = X_E4 X_4C, and the roll turns the image about the optical axis.
TEST(Ecm, CameraMountAndRoll) {
  Pose X_4C = frames::FromPositionRpy(Vec3(0.001, -0.002, 0.005), Vec3(0.0, 0.0, M_PI / 2));
  const ChainModel mounted(EcmClassicParameters(X_4C));
  ChainData data(mounted);
  const JointVector q = Q({0.3, 0.2, 0.1, 0.5});
  ASSERT_EQ(ForwardKinematics(mounted, q, data), KinematicsStatus::kOk);
  EXPECT_LT((data.X_BT.matrix() - (data.X_BL[3] * X_4C).matrix()).norm(), 1e-12);

  const ChainModel plain(EcmClassicParameters());
  ChainData d0(plain), d1(plain);
  ForwardKinematics(plain, Q({0.3, 0.2, 0.1, 0.0}), d0);
  ForwardKinematics(plain, Q({0.3, 0.2, 0.1, 0.5}), d1);
  EXPECT_LT((d0.X_BT.translation() - d1.X_BT.translation()).norm(), 1e-12);
  const Vec3 w = frames::LogSO3(d1.X_BT.linear() * d0.X_BT.linear().transpose());
  EXPECT_LT((w - 0.5 * d0.X_BT.linear().col(2)).norm(), 1e-12);  // roll about the optical axis
}

}  // namespace
}  // namespace hfv::kinematics
