// Inverse kinematics of a kinematics::ChainModel: the scaled Newton iteration q += alpha J^+ e of the report hfv
// re-implements (docs/METHOD.md §Origins), solved to convergence each tick (Solve) or as one scaled step per tick
// for the parity profile (StepOnce).
//
// e = frames::PoseErrorInBase(X_BT(q), X_BT_target): position error [m] and axis-angle rotation error [rad],
// both in base axes; J is the geometric Jacobian at the tool frame (kinematics::ComputeJacobian).
//
// Per iteration of Solve:
// - weighted damped least squares over the joints free this iteration: min |W (J dq - e)|^2 + lambda^2 |dq|^2,
//   W = diag(1, 1, 1, L, L, L), L = rotation_weight_m; lambda^2 = damping_max^2 (1 - (sigma_min / threshold)^2)
//   while sigma_min of W J is below singular_value_threshold, else 0 (then, for the 6-joint PSM, J^-1 whatever W);
// - bounds: every joint stays in [lower, upper] and, with a displacement cap, within velocity_max * tick_s of the
//   initial guess. A joint on a bound whose step would push it further out is frozen for the iteration (the step
//   re-solved without it), a step that would cross a bound is clamped onto it, and a frozen joint the solution
//   needs back inside is released on the next iteration;
// - the step is scaled by gain, then shrunk uniformly to the per-iteration caps (direction kept);
// - stop when both residuals are within tolerance (converged), when the weighted error stopped improving
//   (unreachable: outside the workspace, or blocked by the limits / the cap), or at max_iterations.
//   A solve that does not converge returns the best iterate seen.
//
// Real-time safety: IkWorkspace construction allocates; Solve and StepOnce allocate nothing and never
// throw (bad input gives reason kInvalidInput). IkOptions::Validate throws; call it at configure time.
#pragma once

#include <Eigen/Core>
#include <Eigen/Eigenvalues>

#include "frames/frames.hpp"
#include "kinematics/dh_chain.hpp"

namespace hfv::ik {

enum class IkReason {
  kConverged,      ///< both residuals within tolerance
  kMaxIterations,  ///< still improving when the iteration cap was reached (StepOnce: the one step taken)
  kUnreachable,    ///< the error stopped decreasing: target out of reach, or blocked by limits / displacement cap
  kInvalidInput,   ///< NaN / infinity / wrong size in the target, seed, alpha or options; workspace mismatch
};
const char* ToString(IkReason reason);

struct IkStatus {
  bool converged = false;
  IkReason reason = IkReason::kInvalidInput;
  double residual_position_m = 0.0;    ///< |p_target - p(q_out)| [m]
  double residual_rotation_rad = 0.0;  ///< |log(R_target R(q_out)^T)| [rad]
  int iterations = 0;                  ///< Newton steps taken
  /// A bound shaped the result: some joint of q_out sits on a joint limit (joint_limit_active) or on the
  /// displacement cap (displacement_capped) that was enforced during the solve.
  bool limited = false;
  bool joint_limit_active = false;
  bool displacement_capped = false;
  bool damped = false;             ///< some iteration used lambda > 0 (near a singularity)
  double min_singular_value = 0.0;  ///< sigma_min of W J at the last linearisation (units of W J, see above)
};

struct IkOptions {
  int max_iterations = 50;
  double tolerance_position_m = 1e-6;
  double tolerance_rotation_rad = 1e-5;
  double gain = 1.0;  ///< scalar alpha of Solve, in (0, 1]
  /// L [m/rad]: makes a rotation error comparable to a position error in the least squares and the damping.
  double rotation_weight_m = 0.05;
  double singular_value_threshold = 2e-3;  ///< sigma_min [m] below which damping starts, > 0
  double damping_max = 2e-3;               ///< lambda [m] at sigma_min = 0, > 0
  double max_step_revolute_rad = 0.3;      ///< per-iteration cap on a revolute joint's step, > 0
  double max_step_prismatic_m = 0.03;      ///< per-iteration cap on a prismatic joint's step, > 0
  /// > 0: |q_out - q_seed| <= velocity_max * displacement_cap_tick_s per joint (the per-tick velocity cap);
  /// 0: no cap.
  double displacement_cap_tick_s = 0.0;
  /// Unreachable when the weighted error improved by less than a relative stall_improvement over
  /// stall_iterations consecutive iterations.
  int stall_iterations = 4;
  double stall_improvement = 1e-6;

  /// Throws std::invalid_argument naming the field, its value and what was expected.
  void Validate() const;
  /// Non-throwing form: nullptr when valid, otherwise the name of the first bad field.
  const char* FirstInvalidField() const;
};

/// Preallocated buffers for one model (any number of joints up to kinematics::kMaxJoints).
struct IkWorkspace {
  explicit IkWorkspace(const kinematics::ChainModel& model);

  using Square = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor, kinematics::kMaxJoints,
                               kinematics::kMaxJoints>;
  int num_joints = 0;
  kinematics::ChainData chain;
  kinematics::JointVector q, dq, q_best, lower, upper;
  kinematics::Jacobian J_free;  ///< W J restricted to the free joints
  Square normal;                ///< J_free^T J_free or J_free J_free^T
  Eigen::SelfAdjointEigenSolver<Square> eigen;
  Eigen::Matrix<double, kinematics::kMaxJoints, 1> rhs;
  Eigen::Matrix<int, kinematics::kMaxJoints, 1> free_index;
  kinematics::JointVector tmp;
  Eigen::Matrix<bool, kinematics::kMaxJoints, 1> free, hit_limit, hit_cap, lower_is_cap, upper_is_cap;
};

/// Solves for q_out with X_BT(q_out) = X_BT_target, starting from q_seed.
/// Preconditions (otherwise kInvalidInput): q_seed and q_out of size N, q_seed finite, X_BT_target a finite
/// rigid pose, options valid, workspace built for a model with N joints. An initial guess (q_seed) outside the limits is first
/// clamped into them. q_out always ends within the joint limits (and the displacement cap); on
/// kInvalidInput it is the clamped initial guess when that is usable, otherwise left unchanged.
IkStatus Solve(const kinematics::ChainModel& model, const IkOptions& options, const frames::Pose& X_BT_target,
               const kinematics::JointRef& q_seed, IkWorkspace& workspace, kinematics::JointOut q_out);

/// The report's one scaled step (docs/METHOD.md §Parity): q_out = clamp(q + diag(alpha) J^+ e), J^+ the damped pseudo-inverse above
/// (no freezing, gain unused, per-iteration caps and displacement cap applied). alpha: per-joint gains, size N,
/// finite, >= 0 (the parity profile uses 0.063 [1 1 1 1.2 0.2 0]). The status's residuals are those of q_out;
/// reason is kConverged when they are within tolerance, kMaxIterations otherwise.
IkStatus StepOnce(const kinematics::ChainModel& model, const IkOptions& options, const frames::Pose& X_BT_target,
                  const kinematics::JointRef& q, const kinematics::JointRef& alpha, IkWorkspace& workspace,
                  kinematics::JointOut q_out);

}  // namespace hfv::ik
