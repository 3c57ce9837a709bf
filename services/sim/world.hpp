// The physics core of hfv-sim: a Bullet (float64) world holding the PSM as a fixed-base btMultiBody rooted at
// the RCM, joint position servos through force- and velocity-limited Bullet motors, the command guard
// (validation, counting, watchdog hold), and the compliant skin whose spring is modelled explicitly.
// No DDS and no rendering here.
//
// Frames: W world (z up, skin top at z = 0), R the RCM frame (= the chain's base, pose X_WR, a parameter),
// L_i the modified-DH link frame of joint i (joint i turns about / slides along z of L_i), T the tool tip
// (the chain's tool frame), S the sensor frame = T.
// Units: SI everywhere (m, rad, N, N m, s); joint values rad (revolute) or m (prismatic), joint efforts
// N m or N.
//
// The multibody is built from the kinematics::ChainModel's DH table (one link per joint, no second copy of
// the geometry): Bullet places a link's frame at its centre of mass, so link i's Bullet frame is L_i moved
// by the link's COM offset, with L_i's axes. The jaw is not in the multibody (it is not in the chain): it is
// kinematic, moved toward its target at its velocity cap (JawParameters).
//
// Contact: only the tool tip (the origin of T) touches the skin; the shaft and wrist are out of reach of the
// skin in the scenes we use. No Bullet collision shape ever collides: each link carries a 0.1 mm marker
// sphere (margin 0.1 mm) that is filtered out of collision detection (see world.cpp).
// The skin force (skin.hpp) is computed from the state at the end of each step and applied during the next
// one as an external force on the distal link at the tip point (addLinkForce + addLinkTorque, world axes).
//
// Servo, per joint and physics step (velocity-level, solved by Bullet's constraint solver):
//   v_target = qdot_sp + position_gain_per_s * (q_sp - q), then
//   |v_target| <= v_cap, and toward the setpoint <= sqrt(2 a |q_sp - q|) (brakes in time to stop there),
//   v_target within qdot +- a * dt (the demand never asks for more acceleration than a),
//   and q + v_target * dt within the joint limits,
// with a = accel_limit, driven by a btMultiBodyJointMotor whose
// impulse is limited to effort_limit * dt, so the motor never applies more than effort_limit and a joint
// loaded beyond it gives way. q_sp is the setpoint, interpolated linearly over the steps of a command;
// qdot_sp its rate (feed-forward). Bullet joint-limit constraints stop a joint pushed past a limit (they act
// once the joint reaches it, so it can pass by at most one step's motion before being pushed back).
//
// Hold (command watchdog): the pose latched when the hold begins is where the arm comes to rest braking at
// the servos' acceleration limits from its velocity at that moment (the measured pose if it is still).
//
// Real-time safety: the constructor allocates, validates and throws std::invalid_argument naming the field.
// Step, Tick, TickWithoutCommand, SetJointTarget, SetJawTarget and the accessors allocate nothing in our code and
// never throw; Bullet's internal arrays reach their size in the first step and are reused after that.
// Determinism: the same parameters and the same sequence of calls give bit-identical results (single
// thread, no wall clock, no random numbers).
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <vector>

#include "frames/frames.hpp"
#include "kinematics/dh_chain.hpp"
#include "guard/command_guard.hpp"
#include "sim/skin.hpp"

namespace hfv::sim {

// The command path's types, as World's interface uses them (guard/command_guard.hpp).
using guard::CommandGuard;
using guard::CommandGuardParameters;
using guard::CommandGuardStatus;
using guard::CommandVerdict;
using guard::ForceGuard;
using guard::ForceGuardParameters;
using guard::ForceGuardStatus;
using guard::IsUsable;
using guard::LimitPolicy;

/// (f_x, f_y, f_z [N], tau_x, tau_y, tau_z [N m]).
using Wrench = frames::Vec6;

/// Inertia of one link: mass, centre of mass in the link's DH frame L_i, principal moments about the COM
/// along L_i's axes, and the joint's armature (reflected actuator inertia, kg m^2 for a revolute joint,
/// added to the moment about L_i's z; kg for a prismatic joint, added to the link's mass).
struct LinkInertia {
  double mass_kg = 0.0;                              ///< > 0
  frames::Vec3 com_L_m = frames::Vec3::Zero();       ///< COM in L_i
  frames::Vec3 inertia_kg_m2 = frames::Vec3::Zero(); ///< > 0 each, about the COM, L_i axes
  double armature = 0.0;                             ///< >= 0
};

/// Servo of one joint. The velocity cap is the chain model's VelocityLimits().
struct JointServo {
  double position_gain_per_s = 200.0;  ///< > 0 and < 1 / step_s: inverse time constant of the position loop
  double effort_limit = 1.0;           ///< > 0: N m (revolute) or N (prismatic), the motor's force limit
  /// > 0: rad/s^2 or m/s^2, the acceleration the servo demands at most; keep it below effort_limit / the
  /// joint's largest apparent inertia, so that the motor can follow it (otherwise moves overshoot).
  double accel_limit = 50.0;
};

/// The jaw, kinematic: it moves toward its target by at most velocity_limit x the time advanced (Step: one
/// step; Tick, TickWithoutCommand: one tick, in one move). Angles in rad.
struct JawParameters {
  double lower_rad = -0.349;  ///< finite, lower < upper
  double upper_rad = 1.396;
  double q_initial_rad = 0.0;  ///< within [lower, upper]; also the initial target
  double velocity_limit_rad_per_s = 5.0;  ///< finite and > 0
};

struct WorldParameters {
  frames::Pose X_WR = frames::Pose::Identity();  ///< the RCM (PSM base) in the world; a valid pose
  double step_s = 0.001;                         ///< physics step, > 0
  int steps_per_tick = 33;                       ///< physics steps per tick, >= 1
  /// Gravity in the world [m/s^2]. Default zero: the dVRK compensates the arm's gravity, so the servo
  /// sees none (a non-zero value loads the motors; the servo has no gravity feed-forward).
  frames::Vec3 gravity_W_m_s2 = frames::Vec3::Zero();
  std::vector<LinkInertia> links;   ///< one per joint (size N)
  std::vector<JointServo> servos;   ///< one per joint (size N)
  SkinParameters skin;
  double watchdog_s = 0.1;          ///< command watchdog, sim time (docs/METHOD.md §Safety)
  LimitPolicy limit_policy = LimitPolicy::kReject;
  /// Force guard (ForceGuard in command_guard.hpp) on every usable command, with the skin's stiffness: the guard
  /// level [N] (<= 0: off, the default of this library; hfv-sim takes it from sim.force_guard_n) and the
  /// prediction's horizon [s] (> 0; >= one tick so that a tick's command cannot pass the guard level).
  double force_guard_n = 0.0;
  double force_guard_horizon_s = 0.1;
  /// Per-command step cap (CommandGuardParameters::max_step): each joint may move at most its velocity cap x
  /// one tick (steps_per_tick x step_s) x this factor from the measured joints in one command. <= 0: off (the
  /// default of this library; hfv-sim uses 1 + sim.command_step_margin).
  double command_step_cap_factor = 0.0;
  kinematics::JointVector q_initial;  ///< initial configuration, size N, within the limits
  JawParameters jaw;
  int solver_iterations = 50;         ///< Bullet constraint-solver iterations per step, >= 1
};

/// Defaults for the PSM classic + LND (6 joints; see world.cpp for the values and why), with the RCM at
/// X_WR and q_initial = (0, 0, 0.1 m, 0, 0, 0). Throws std::invalid_argument when the model does not have 6
/// joints. Not real-time safe.
WorldParameters DefaultPsmWorldParameters(const kinematics::ChainModel& model,
                                          const frames::Pose& X_WR = frames::Pose::Identity());

/// Joint state, size N: position (rad | m), velocity (rad/s | m/s), effort the motor applied over the step
/// (N m | N; 0 when the motor is force-free).
struct JointState {
  kinematics::JointVector position;
  kinematics::JointVector velocity;
  kinematics::JointVector effort;
};

/// Everything about the state at the end of one physics step.
struct StepRecord {
  std::int64_t step = 0;   ///< number of steps done since construction (this one included)
  double time_s = 0.0;     ///< sim time = step * step_s
  JointState joints;
  frames::Pose X_WT = frames::Pose::Identity();
  frames::Pose X_RT = frames::Pose::Identity();
  frames::Vec3 v_tip_W_m_s = frames::Vec3::Zero();  ///< linear velocity of the tip point, world axes
  SkinContact contact;     ///< contact at this state (the force applied during the next step)
  /// The wrench the tool exerts on the skin (= -skin force on the tool), at the tip, in S = T axes. The
  /// force acts at the tip point, so the moment is zero. Tool perpendicular to the skin and pushing: f_z > 0.
  Wrench wrench_S = Wrench::Zero();
  kinematics::JointVector setpoint;         ///< servo setpoint q_sp used in this step
  kinematics::JointVector velocity_target;  ///< motor velocity target used in this step
  bool holding = false;                     ///< the command guard held the arm in this step
};

/// One tick: the steps of one command period. Buffers are sized at construction.
struct TickRecord {
  std::int64_t tick = 0;             ///< ticks done since construction (this one included)
  double time_s = 0.0;               ///< sim time at the end of the tick
  int samples_n = 0;                 ///< = steps_per_tick
  std::vector<Wrench> wrench_S;      ///< one per step (1 kHz by default), oldest first; size steps_per_tick
  std::vector<double> normal_force_n;  ///< true normal force per step; size steps_per_tick
  double normal_force_min_n = 0.0;
  double normal_force_max_n = 0.0;
  double normal_force_end_n = 0.0;
  double tangential_force_max_n = 0.0;  ///< max |friction force| over the tick's steps
  double penetration_end_m = 0.0;
  double penetration_max_m = 0.0;
  JointState joints;                 ///< at the end of the tick
  frames::Pose X_WT = frames::Pose::Identity();
  frames::Pose X_RT = frames::Pose::Identity();
  std::array<frames::Pose, kinematics::kMaxJoints> X_WL;  ///< link frames L_1..L_N in W (entries >= N unused)
  CommandVerdict verdict = CommandVerdict::kAccepted;  ///< of the tick's command (kAccepted if none was given)
  bool command_given = false;
  CommandGuardStatus guard;          ///< at the end of the tick
  ForceGuardStatus force_guard;      ///< at the end of the tick
};

class World {
 public:
  /// Builds the Bullet world. Throws std::invalid_argument naming the field, actual vs expected.
  World(const kinematics::ChainModel& model, WorldParameters parameters);
  ~World();
  World(const World&) = delete;
  World& operator=(const World&) = delete;

  /// The per-tick command: checks q_target through the command guard (non-finite / wrong size rejected,
  /// out of limits rejected or clamped, a step from the measured joints beyond the step cap rejected, counted;
  /// a usable command feeds the watchdog and ends a hold), then through the force guard when it is on: from the
  /// true contact force, the tip's depth and approach speed along the local skin normal measured now, every
  /// setpoint of the interpolated move (the `steps` steps from the current setpoint to the target, not only
  /// its end) is held to ForceGuard::AllowedDepth; depth beside the skin's footprint counts as 0, so a move
  /// entering the skin from the side is judged by the depth it enters at. A move that goes too deep has its
  /// end's motion into the skin removed (joint values moved, least squares, along the depth gradient until its
  /// tip ends at the allowed depth), then, if its path still dips too deep on the way, is shortened (the
  /// largest fraction of it whose path stays within; the measured joints if none) and returns kForceLimited;
  /// the rest of the motion is kept, and a retreat is never touched. Then it moves the servo setpoint linearly
  /// from where it is to the target over the next `steps` physics steps (steps < 1 counts as 1). A rejected
  /// command changes nothing. Real-time safe.
  CommandVerdict SetJointTarget(const kinematics::JointRef& q_target, int steps);

  /// The jaw's target, clamped into its limits; a non-finite value is ignored. Not judged by the command guard:
  /// the jaw follows it from the next Step or Tick on, whatever the arm's command. Real-time safe.
  void SetJawTarget(double q_rad);

  /// Holds the arm from the next step on, as the watchdog does (the pose it can stop at, latched once), until
  /// the next usable command. For the owner's reasons (a refused commander). Real-time safe.
  void HoldNow() { hold_now_ = true; }

  /// One physics step of step_s, and the jaw's move over it. Real-time safe.
  void Step();

  /// SetJointTarget(q_cmd, steps_per_tick), then TickWithoutCommand. Real-time safe.
  const TickRecord& Tick(const kinematics::JointRef& q_cmd);
  /// steps_per_tick physics steps with no new command (the watchdog keeps counting), then the jaw's move over the
  /// tick (steps_per_tick x step_s). Real-time safe.
  const TickRecord& TickWithoutCommand();

  // --- Setup and test hooks (not for the command path) ---

  /// Resets joint positions (and velocities to qdot, zero by default) and the setpoint to q, and restarts
  /// the watchdog. For an initial configuration and for tests only: this teleports the arm. Returns false
  /// (and does nothing) for a wrong size, a non-finite value or q outside the limits.
  bool ResetJointState(const kinematics::JointRef& q);
  /// A constant external force [N, world axes] on the tool tip, applied every step until changed (a
  /// disturbance for tests and scenarios; not part of the recorded contact wrench). Non-finite -> ignored.
  void SetExternalTipForce(const frames::Vec3& f_W);
  /// Changes joint i's motor force limit; 0 makes the joint force-free (the servo then does not act on it).
  /// Returns false (and does nothing) for a bad index or a negative / non-finite value.
  bool SetMotorEffortLimit(int joint, double effort_limit);

  // --- State ---
  const StepRecord& LastStep() const { return last_; }
  const TickRecord& LastTick() const { return tick_; }
  const CommandGuardStatus& GuardStatus() const { return guard_.Status(); }
  const ForceGuardStatus& ForceGuardState() const { return force_guard_.Status(); }
  double Time_s() const { return last_.time_s; }
  /// The jaw's angle [rad] after the last Step or Tick.
  double Jaw_rad() const { return jaw_q_; }
  /// Link frame L_i (0-based joint index i) in W, read from Bullet's multibody (localFrameToWorld /
  /// localPosToWorld of the link, minus its COM offset), after the last step.
  frames::Pose BulletLinkFrame_W(int i) const;
  /// Tool tip frame T in W from Bullet (the distal link's frame composed with the chain's X_NT).
  frames::Pose BulletToolFrame_W() const;

  const kinematics::ChainModel& Model() const { return model_; }
  const WorldParameters& Parameters() const { return parameters_; }

 private:
  struct Bullet;
  void StepPhysics();      // one step of the arm and the skin (Step without the jaw)
  void AdvanceJaw(double dt_s);
  void ReadState();        // fills last_ from Bullet and computes the contact
  void ApplyServo();       // interpolation, watchdog, motor targets
  // Whether the surface point lies inside the skin's footprint widened by margin_m on every side.
  bool OverSkin(const surface::Closest& on, double margin_m) const;
  // The force guard's widening of the footprint for commanded points [m] (see GuardedDepth): well above the
  // servo's lateral tracking error (0.1 mm at 10 mm/s), well below any skin's size.
  static constexpr double kFootprintMargin_m = 1e-3;
  // Depth of the tip at q (FK) below the skin's surface along the normal at its closest point [m] (-inf if
  // none; beside the footprint, widened by kFootprintMargin_m, at most 0: nothing is touched there), and that
  // normal.
  double GuardedDepth(const kinematics::JointRef& q, frames::Vec3* normal_W);
  // The largest excess over the force guard's allowance of the setpoints of a move from sp_ to q_end over
  // `steps` steps [m] (> 0: too deep somewhere), the normal at the worst point.
  double WorstPathExcess(const kinematics::JointVector& q_end, int steps, double d_allow, double d_start,
                         frames::Vec3* normal_W);
  bool LimitDepth(kinematics::JointVector& q, int steps);  // the force guard on a usable command; true: cut

  kinematics::ChainModel model_;
  WorldParameters parameters_;
  int n_ = 0;
  std::unique_ptr<Bullet> bullet_;
  CommandGuard guard_;
  ForceGuard force_guard_;
  kinematics::ChainData kin_;
  kinematics::ChainData guard_kin_;  // the force guard's FK / Jacobian of commanded joints
  // Setpoint interpolation: q_sp = start + (end - start) * k / n for step k of n.
  kinematics::JointVector sp_start_, sp_end_, sp_, sp_rate_;
  int sp_k_ = 0, sp_n_ = 1;
  bool hold_now_ = false;  // HoldNow(): begin a hold at the next step
  kinematics::JointVector effort_limit_;
  kinematics::JointVector command_scratch_;
  kinematics::JointVector path_scratch_, guard_end_, guard_try_;  // the force guard's path checks
  kinematics::JointVector brake_q_;
  frames::Vec3 external_tip_force_W_ = frames::Vec3::Zero();
  double jaw_q_ = 0.0, jaw_target_ = 0.0;  // rad
  StepRecord last_;
  TickRecord tick_;
};

}  // namespace hfv::sim
