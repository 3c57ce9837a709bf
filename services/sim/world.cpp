#include "sim/world.hpp"

#include <btBulletDynamicsCommon.h>

#include <BulletDynamics/Featherstone/btMultiBody.h>
#include <BulletDynamics/Featherstone/btMultiBodyConstraintSolver.h>
#include <BulletDynamics/Featherstone/btMultiBodyDynamicsWorld.h>
#include <BulletDynamics/Featherstone/btMultiBodyJointLimitConstraint.h>
#include <BulletDynamics/Featherstone/btMultiBodyJointMotor.h>
#include <BulletDynamics/Featherstone/btMultiBodyLinkCollider.h>

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>

namespace hfv::sim {
namespace {

using frames::Mat3;
using frames::Pose;
using frames::Vec3;
using kinematics::JointType;
using kinematics::JointVector;

btVector3 ToBt(const Vec3& v) { return btVector3(v.x(), v.y(), v.z()); }
Vec3 FromBt(const btVector3& v) { return Vec3(v.x(), v.y(), v.z()); }
btMatrix3x3 ToBtMat(const Mat3& R) {
  return btMatrix3x3(R(0, 0), R(0, 1), R(0, 2), R(1, 0), R(1, 1), R(1, 2), R(2, 0), R(2, 1), R(2, 2));
}
Mat3 FromBt(const btMatrix3x3& m) {
  Mat3 R;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) R(r, c) = m[r][c];
  return R;
}
btQuaternion QuatOf(const Mat3& R) {
  btQuaternion q;
  ToBtMat(R).getRotation(q);
  return q;
}

Mat3 RotX(double a) { return Eigen::AngleAxisd(a, Vec3::UnitX()).toRotationMatrix(); }
Mat3 RotZ(double a) { return Eigen::AngleAxisd(a, Vec3::UnitZ()).toRotationMatrix(); }

[[noreturn]] void Fail(const std::string& field, const std::string& actual, const std::string& expected) {
  throw std::invalid_argument("WorldParameters." + field + " = " + actual + ", expected " + expected);
}
template <typename T>
std::string Str(const T& v) {
  std::ostringstream os;
  os << v;
  return os.str();
}

void Validate(const kinematics::ChainModel& model, const WorldParameters& p) {
  const int n = model.NumJoints();
  if (!frames::IsValidPose(p.X_WR)) Fail("X_WR", "(not a rigid transform)", "a finite rigid transform");
  if (!std::isfinite(p.step_s) || p.step_s <= 0.0) Fail("step_s", Str(p.step_s), "finite and > 0");
  if (p.steps_per_tick < 1) Fail("steps_per_tick", Str(p.steps_per_tick), ">= 1");
  if (!p.gravity_W_m_s2.allFinite()) Fail("gravity_W_m_s2", "(not finite)", "finite");
  if (static_cast<int>(p.links.size()) != n) Fail("links.size()", Str(p.links.size()), Str(n) + " (joints of the model)");
  if (static_cast<int>(p.servos.size()) != n) Fail("servos.size()", Str(p.servos.size()), Str(n) + " (joints of the model)");
  for (int i = 0; i < n; ++i) {
    const std::string li = "links[" + std::to_string(i) + "].";
    const LinkInertia& l = p.links[static_cast<size_t>(i)];
    if (!std::isfinite(l.mass_kg) || l.mass_kg <= 0.0) Fail(li + "mass_kg", Str(l.mass_kg), "finite and > 0");
    if (!l.com_L_m.allFinite()) Fail(li + "com_L_m", "(not finite)", "finite");
    if (!l.inertia_kg_m2.allFinite() || l.inertia_kg_m2.minCoeff() <= 0.0)
      Fail(li + "inertia_kg_m2", Str(l.inertia_kg_m2.transpose()), "finite and > 0 each");
    if (!std::isfinite(l.armature) || l.armature < 0.0) Fail(li + "armature", Str(l.armature), "finite and >= 0");
    const std::string si = "servos[" + std::to_string(i) + "].";
    const JointServo& s = p.servos[static_cast<size_t>(i)];
    if (!std::isfinite(s.position_gain_per_s) || s.position_gain_per_s <= 0.0 || s.position_gain_per_s * p.step_s >= 1.0)
      Fail(si + "position_gain_per_s", Str(s.position_gain_per_s), "> 0 and < 1 / step_s = " + Str(1.0 / p.step_s));
    if (!std::isfinite(s.effort_limit) || s.effort_limit <= 0.0) Fail(si + "effort_limit", Str(s.effort_limit), "finite and > 0");
    if (!std::isfinite(s.accel_limit) || s.accel_limit <= 0.0) Fail(si + "accel_limit", Str(s.accel_limit), "finite and > 0");
  }
  if (!std::isfinite(p.watchdog_s) || p.watchdog_s <= 0.0) Fail("watchdog_s", Str(p.watchdog_s), "finite and > 0");
  if (p.q_initial.size() != n) Fail("q_initial.size()", Str(p.q_initial.size()), Str(n));
  if (!kinematics::WithinLimits(model, p.q_initial)) Fail("q_initial", Str(p.q_initial.transpose()), "finite and within the joint limits");
  if (p.solver_iterations < 1) Fail("solver_iterations", Str(p.solver_iterations), ">= 1");
  if (!std::isfinite(p.force_guard_n)) Fail("force_guard_n", Str(p.force_guard_n), "finite (<= 0: off)");
  if (!std::isfinite(p.force_guard_horizon_s) || p.force_guard_horizon_s <= 0.0) {
    Fail("force_guard_horizon_s", Str(p.force_guard_horizon_s), "finite and > 0");
  }
  const JawParameters& jaw = p.jaw;
  if (!std::isfinite(jaw.lower_rad) || !std::isfinite(jaw.upper_rad) || !(jaw.lower_rad < jaw.upper_rad)) {
    Fail("jaw.upper_rad", Str(jaw.upper_rad), "finite and above jaw.lower_rad = " + Str(jaw.lower_rad));
  }
  if (!(jaw.q_initial_rad >= jaw.lower_rad && jaw.q_initial_rad <= jaw.upper_rad)) {
    Fail("jaw.q_initial_rad", Str(jaw.q_initial_rad), "within [jaw.lower_rad, jaw.upper_rad]");
  }
  if (!std::isfinite(jaw.velocity_limit_rad_per_s) || jaw.velocity_limit_rad_per_s <= 0.0) {
    Fail("jaw.velocity_limit_rad_per_s", Str(jaw.velocity_limit_rad_per_s), "finite and > 0");
  }
  if (!std::isfinite(p.command_step_cap_factor)) {
    Fail("command_step_cap_factor", Str(p.command_step_cap_factor), "finite (<= 0: off)");
  }
  try {
    p.skin.Validate();
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(std::string("WorldParameters.skin: ") + e.what());
  }
}

ForceGuardParameters MakeForceGuardParameters(const WorldParameters& p) {
  ForceGuardParameters f;
  f.guard_n = p.force_guard_n;
  f.horizon_s = p.force_guard_horizon_s;
  f.stiffness_n_per_m = p.skin.stiffness_n_per_m;
  return f;
}

}  // namespace

WorldParameters DefaultPsmWorldParameters(const kinematics::ChainModel& model, const Pose& X_WR) {
  if (model.NumJoints() != 6) {
    throw std::invalid_argument("DefaultPsmWorldParameters: model " + model.Name() + " has " +
                                std::to_string(model.NumJoints()) + " joints, expected 6 (PSM)");
  }
  WorldParameters p;
  p.X_WR = X_WR;
  // Effective inertias. The arm's outer links (yaw, pitch parallelogram) are lumped at the RCM with a
  // moment of 0.02 kg m^2 and 0.01 kg m^2 of armature: the real links weigh kilograms but are gravity
  // compensated and position servoed, and only their apparent inertia shapes the servo response. The
  // instrument is light (~0.3 kg in all): housing + shaft on the insertion stage (COM 0.1 m in front of
  // L3's origin, which sits 0.4162 m behind the wrist), the rotating shaft on the roll link (COM mid-shaft),
  // grams for the wrist pieces. The wrist joints get 1e-4 kg m^2 of armature (cable-driven, geared
  // motors): without it their moments (~1e-7) make the explicit skin friction at the tip stiff for a 1 ms step.
  p.links = {
      {1.0, Vec3::Zero(), Vec3(0.02, 0.02, 0.02), 0.01},             // outer_yaw
      {1.0, Vec3::Zero(), Vec3(0.02, 0.02, 0.02), 0.01},             // outer_pitch
      {0.25, Vec3(0.0, 0.0, 0.1), Vec3(3.6e-3, 3.6e-3, 2e-5), 0.05}, // outer_insertion (armature in kg)
      {0.05, Vec3(0.0, 0.0, -0.2), Vec3(6.7e-4, 6.7e-4, 1e-6), 1e-4},  // outer_roll
      {0.005, Vec3::Zero(), Vec3(1e-7, 1e-7, 1e-7), 1e-4},            // outer_wrist_pitch
      {0.005, 0.5 * model.ToolTransform().translation(), Vec3(1e-7, 1e-7, 1e-7), 1e-4},  // outer_wrist_yaw
  };
  // Position loop 100 1/s (10 ms time constant); force limits of the order of the dVRK's: 10 N m on the outer
  // yaw/pitch, 20 N on the insertion, 1 N m on the roll, 0.5 N m on the wrist. Acceleration limits below
  // what those limits give at the largest apparent inertia (yaw/pitch ~0.09 kg m^2 at low insertion ->
  // ~110 rad/s^2; insertion ~0.3 kg -> ~65 m/s^2; roll and wrist >= 1e-4 kg m^2 -> >= 2000 rad/s^2).
  p.servos = {{100.0, 10.0, 80.0}, {100.0, 10.0, 80.0}, {100.0, 20.0, 40.0},
              {100.0, 1.0, 500.0}, {100.0, 0.5, 500.0}, {100.0, 0.5, 500.0}};
  p.q_initial = JointVector::Zero(6);
  p.q_initial[2] = 0.1;
  return p;
}

// Nothing in the world collides (see `marker_shape`), so Bullet's pools of contact manifolds and collision
// algorithms are kept small: the defaults (4096 of each) are 7 MB of memory written once at construction, a
// tenth of hfv-sim's resident set. A pool that runs out falls back to the heap.
namespace {
btDefaultCollisionConstructionInfo SmallCollisionPools() {
  btDefaultCollisionConstructionInfo info;
  info.m_defaultMaxPersistentManifoldPoolSize = 16;
  info.m_defaultMaxCollisionAlgorithmPoolSize = 16;
  return info;
}
}  // namespace

struct World::Bullet {
  btDefaultCollisionConfiguration collision_config{SmallCollisionPools()};
  btCollisionDispatcher dispatcher{&collision_config};
  btDbvtBroadphase broadphase;
  btMultiBodyConstraintSolver solver;
  btMultiBodyDynamicsWorld world{&dispatcher, &broadphase, &solver, &collision_config};
  std::unique_ptr<btMultiBody> body;
  std::vector<std::unique_ptr<btMultiBodyJointMotor>> motors;
  std::vector<std::unique_ptr<btMultiBodyJointLimitConstraint>> limits;
  // Bullet's constraint solver only runs for a world with collision objects, so every link carries a
  // 0.1 mm sphere (a sphere's margin is its radius) in collision group 0 with mask 0: it never collides.
  btSphereShape marker_shape{1e-4};
  std::vector<std::unique_ptr<btMultiBodyLinkCollider>> colliders;
  std::vector<Vec3> com_L_m;  // per link, the COM offset from L_i (Bullet's link frame is at the COM)
  btAlignedObjectArray<btQuaternion> scratch_world_to_local;
  btAlignedObjectArray<btVector3> scratch_local_origin;

  ~Bullet() {
    for (auto& m : motors) world.removeMultiBodyConstraint(m.get());
    for (auto& l : limits) world.removeMultiBodyConstraint(l.get());
    for (auto& c : colliders) world.removeCollisionObject(c.get());
    if (body) world.removeMultiBody(body.get());
  }
};

World::World(const kinematics::ChainModel& model, WorldParameters parameters)
    : model_(model),
      parameters_((Validate(model, parameters), std::move(parameters))),
      n_(model.NumJoints()),
      bullet_(std::make_unique<Bullet>()),
      guard_(guard::ChainGuardParameters(model_, parameters_.watchdog_s, parameters_.limit_policy,
                                         parameters_.command_step_cap_factor, parameters_.step_s,
                                         parameters_.steps_per_tick),
             0.0),
      force_guard_(MakeForceGuardParameters(parameters_)),
      kin_(model_),
      guard_kin_(model_) {
  const auto& p = parameters_;
  jaw_q_ = p.jaw.q_initial_rad;
  jaw_target_ = jaw_q_;
  Bullet& b = *bullet_;
  b.world.setGravity(ToBt(p.gravity_W_m_s2));
  // Islands stay split (the default): Bullet 3.24's unsplit path passes the rigid-constraint count as the
  // multibody-constraint count, so no motor or limit would ever be solved. The link colliders below put the
  // arm into one island.
  btContactSolverInfo& info = b.world.getSolverInfo();
  info.m_numIterations = p.solver_iterations;
  info.m_leastSquaresResidualThreshold = 0.0;  // always run all iterations: same work every step

  b.body = std::make_unique<btMultiBody>(n_, 1.0, btVector3(1.0, 1.0, 1.0), /*fixedBase=*/true, /*canSleep=*/false);
  btMultiBody& mb = *b.body;
  mb.setBaseWorldTransform(btTransform(QuatOf(p.X_WR.linear()), ToBt(p.X_WR.translation())));
  b.com_L_m.resize(static_cast<size_t>(n_));
  for (int i = 0; i < n_; ++i) {
    const kinematics::DhJoint& j = model_.Joint(i);
    const LinkInertia& l = p.links[static_cast<size_t>(i)];
    b.com_L_m[static_cast<size_t>(i)] = l.com_L_m;
    const Vec3 com_parent = i == 0 ? Vec3::Zero() : p.links[static_cast<size_t>(i - 1)].com_L_m;
    // Bullet's parent-to-this rotation maps parent-frame vectors into this frame: R_PL^T at q = 0.
    const bool revolute = j.type == JointType::kRevolute;
    const Mat3 R_PL0 = RotX(j.alpha_rad) * RotZ(revolute ? j.offset : j.theta_rad);
    const btQuaternion rot_parent_to_this = QuatOf(R_PL0.transpose());
    double mass = l.mass_kg;
    Vec3 inertia = l.inertia_kg_m2;
    if (revolute) {
      inertia.z() += l.armature;
    } else {
      mass += l.armature;
    }
    // L_i's origin in L_{i-1} at q = 0: (a, 0, 0) + R_PL0 (0, 0, d) with d = d_m (revolute) or offset
    // (prismatic; the joint value then slides along L_i's z).
    const Vec3 origin_P = Vec3(j.a_m, 0.0, 0.0) + R_PL0 * Vec3(0.0, 0.0, revolute ? j.d_m : j.offset);
    const btVector3 parent_com_to_pivot = ToBt(origin_P - com_parent);
    const btVector3 pivot_to_com = ToBt(l.com_L_m);
    if (revolute) {
      mb.setupRevolute(i, mass, ToBt(inertia), i - 1, rot_parent_to_this, btVector3(0, 0, 1), parent_com_to_pivot,
                       pivot_to_com, true);
    } else {
      mb.setupPrismatic(i, mass, ToBt(inertia), i - 1, rot_parent_to_this, btVector3(0, 0, 1), parent_com_to_pivot,
                        pivot_to_com, true);
    }
  }
  mb.finalizeMultiDof();
  mb.setLinearDamping(0.0);
  mb.setAngularDamping(0.0);
  mb.setHasSelfCollision(false);
  for (int i = 0; i < n_; ++i) mb.setJointPos(i, p.q_initial[i]);
  b.scratch_world_to_local.resize(n_ + 1);
  b.scratch_local_origin.resize(n_ + 1);
  mb.forwardKinematics(b.scratch_world_to_local, b.scratch_local_origin);
  b.world.addMultiBody(&mb);
  for (int i = 0; i < n_; ++i) {
    auto collider = std::make_unique<btMultiBodyLinkCollider>(&mb, i);
    collider->setCollisionShape(&b.marker_shape);
    collider->setWorldTransform(mb.getLink(i).m_cachedWorldTransform);
    b.world.addCollisionObject(collider.get(), 0, 0);
    mb.getLink(i).m_collider = collider.get();
    b.colliders.push_back(std::move(collider));
  }

  effort_limit_.resize(n_);
  for (int i = 0; i < n_; ++i) {
    effort_limit_[i] = p.servos[static_cast<size_t>(i)].effort_limit;
    auto motor = std::make_unique<btMultiBodyJointMotor>(&mb, i, 0, 0.0, effort_limit_[i] * p.step_s);
    motor->setPositionTarget(0.0, 0.0);  // the position loop is ours (ApplyServo): kp = 0
    motor->setVelocityTarget(0.0, 1.0);
    motor->setErp(1.0);
    motor->setRhsClamp(model_.VelocityLimits()[i]);
    motor->finalizeMultiDof();  // sizes its data (the applied impulse is read before the first solve)
    b.world.addMultiBodyConstraint(motor.get());
    b.motors.push_back(std::move(motor));
    auto limit = std::make_unique<btMultiBodyJointLimitConstraint>(&mb, i, model_.LowerLimits()[i], model_.UpperLimits()[i]);
    limit->finalizeMultiDof();
    b.world.addMultiBodyConstraint(limit.get());
    b.limits.push_back(std::move(limit));
  }

  sp_start_ = p.q_initial;
  sp_end_ = p.q_initial;
  sp_ = p.q_initial;
  sp_rate_ = JointVector::Zero(n_);
  sp_k_ = 1;
  sp_n_ = 1;
  command_scratch_ = p.q_initial;
  path_scratch_ = p.q_initial;
  guard_end_ = p.q_initial;
  guard_try_ = p.q_initial;
  brake_q_ = p.q_initial;
  last_.joints.position = p.q_initial;
  last_.joints.velocity = JointVector::Zero(n_);
  last_.joints.effort = JointVector::Zero(n_);
  last_.setpoint = sp_;
  last_.velocity_target = JointVector::Zero(n_);
  tick_.wrench_S.assign(static_cast<size_t>(p.steps_per_tick), Wrench::Zero());
  tick_.normal_force_n.assign(static_cast<size_t>(p.steps_per_tick), 0.0);
  tick_.X_WL.fill(Pose::Identity());
  ReadState();
  tick_.joints = last_.joints;
  tick_.guard = guard_.Status();
  tick_.force_guard = force_guard_.Status();
}

World::~World() = default;

bool World::OverSkin(const surface::Closest& on, double margin_m) const {
  const auto& p = parameters_;
  return on.ok && std::abs(on.point_W.x() - p.skin.center_x_m) <= 0.5 * p.skin.size_x_m + margin_m &&
         std::abs(on.point_W.y() - p.skin.center_y_m) <= 0.5 * p.skin.size_y_m + margin_m;
}

double World::GuardedDepth(const kinematics::JointRef& q, Vec3* normal_W) {
  const auto& p = parameters_;
  kinematics::ForwardKinematics(model_, q, guard_kin_);
  const Vec3 tip_W = p.X_WR * guard_kin_.X_BT.translation();
  const surface::Closest on = p.skin.surface.Nearest(tip_W);
  if (!on.ok) return -INFINITY;
  if (normal_W != nullptr) *normal_W = on.normal_W;
  const double depth = -on.signed_distance_m;
  // Beside the skin nothing is touched: a point below the skin's top there counts as on the surface (depth 0),
  // so that entering the skin from the side is judged by the depth it enters at. The footprint is widened by
  // kFootprintMargin_m: the skin's side is a step in force (k x depth), and a setpoint held just outside it
  // would let the servo's tracking error carry the tip over it.
  const bool over = OverSkin(on, kFootprintMargin_m);
  return over ? depth : std::min(depth, 0.0);
}

double World::WorstPathExcess(const JointVector& q_end, int steps, double d_allow, double d_start, Vec3* normal_W) {
  double worst = -INFINITY;
  for (int k = 1; k <= steps; ++k) {
    // The servo's setpoint at step k of the move (ApplyServo interpolates the same way; the end exactly).
    const double s = static_cast<double>(k) / static_cast<double>(steps);
    path_scratch_ = k == steps ? q_end : JointVector(sp_ + (q_end - sp_) * s);
    Vec3 n_W = Vec3::UnitZ();
    const double d = GuardedDepth(path_scratch_, &n_W);
    // Allowed at this point: d_allow, or the chord from the setpoint's own depth to d_allow when the setpoint is
    // already deeper (the tip lags it): only a new push into the skin is an excess. The end: d_allow exactly.
    const double allowed = k == steps ? d_allow : std::max(d_allow, (1.0 - s) * d_start + s * d_allow);
    const double e = d - allowed;
    // NaN counts as the worst: a path the guard cannot judge is not let through.
    if (!(e <= worst)) {
      worst = std::isnan(e) ? INFINITY : e;
      if (normal_W != nullptr) *normal_W = n_W;
    }
  }
  return worst;
}

bool World::LimitDepth(JointVector& q, int steps) {
  const auto& p = parameters_;
  steps = std::max(1, steps);
  const double f_now = last_.contact.normal_force_n;
  const Vec3 tip_now = last_.X_WT.translation();
  // Depth and approach speed along the local normal at the tip's closest surface point, now.
  const surface::Closest on_now = p.skin.surface.Nearest(tip_now);
  const double d_now = on_now.ok ? (OverSkin(on_now, 0.0) ? -on_now.signed_distance_m
                                                     : std::min(-on_now.signed_distance_m, 0.0))
                                 : -INFINITY;
  const double v_now = -last_.v_tip_W_m_s.dot(on_now.normal_W);
  const double command_s = static_cast<double>(steps) * p.step_s;
  const double d_allow = force_guard_.AllowedDepth(f_now, d_now, v_now, command_s);
  const double tol = force_guard_.Parameters().depth_tolerance_m;
  const double d_start = GuardedDepth(sp_, nullptr);
  // The whole move is judged, not its end: every setpoint of the interpolated path (a side entry, a sweep along
  // the skin, a path dipping between its end points) is held to d_allow.
  const double excess = WorstPathExcess(q, steps, d_allow, d_start, nullptr);
  if (!(excess > tol)) {
    force_guard_.Count(false, 0.0, last_.time_s);
    return false;
  }
  // 1. Remove the end's motion into the skin: Gauss-Newton on the end tip's depth, the least-squares joint change
  // along the depth gradient g = -n_R^T J_v (n_R the local skin normal at the commanded tip, in R), clamped into
  // the joint limits. The motion along the skin is kept.
  Vec3 n_end_W = on_now.normal_W;
  double d_end = GuardedDepth(q, &n_end_W);
  for (int iter = 0; iter < 6 && d_end > d_allow + tol; ++iter) {
    const Vec3 n_R = p.X_WR.linear().transpose() * n_end_W;
    kinematics::ComputeJacobian(model_, q, guard_kin_);
    const JointVector g = -(n_R.transpose() * guard_kin_.J_T.topRows<3>()).transpose();
    const double gg = g.squaredNorm();
    if (!(gg > 1e-12)) break;
    q -= g * ((d_end - d_allow) / gg);
    kinematics::ClampToLimits(model_, q);
    d_end = GuardedDepth(q, &n_end_W);
  }
  // 2. If the path still goes too deep on the way (it enters from the side, or dips), shorten the move: the
  // largest fraction a of it (q = sp + a (q - sp), bisection) whose whole path stays within the allowance.
  bool ok = q.allFinite() && WorstPathExcess(q, steps, d_allow, d_start, nullptr) <= tol;
  if (!ok && q.allFinite()) {
    guard_end_ = q;
    double lo = 0.0, hi = 1.0;
    for (int iter = 0; iter < 12; ++iter) {
      const double a = 0.5 * (lo + hi);
      guard_try_ = sp_ + (guard_end_ - sp_) * a;
      if (WorstPathExcess(guard_try_, steps, d_allow, d_start, nullptr) <= tol) {
        lo = a;
      } else {
        hi = a;
      }
    }
    q = sp_ + (guard_end_ - sp_) * lo;
    ok = lo > 0.0 || WorstPathExcess(q, steps, d_allow, d_start, nullptr) <= tol;
  }
  if (!ok || !q.allFinite()) {
    // Fall back on the measured joints: the tip stays where it is (depth d_now <= d_allow).
    q = last_.joints.position;
    kinematics::ClampToLimits(model_, q);
  }
  force_guard_.Count(true, std::isfinite(excess) ? excess : 0.0, last_.time_s);
  return true;
}

CommandVerdict World::SetJointTarget(const kinematics::JointRef& q_target, int steps) {
  CommandVerdict v = guard_.Submit(q_target, last_.time_s, last_.joints.position, command_scratch_);
  if (!IsUsable(v)) return v;
  if (force_guard_.Enabled() && LimitDepth(command_scratch_, steps)) v = CommandVerdict::kForceLimited;
  sp_start_ = sp_;
  sp_end_ = command_scratch_;  // finite and within the limits (the guard clamps)
  sp_k_ = 0;
  sp_n_ = std::max(1, steps);
  return v;
}

void World::ApplyServo() {
  const auto& p = parameters_;
  const double dt = p.step_s;
  // The pose a hold would latch now: where each joint comes to rest when it brakes at its servo's
  // acceleration limit from its measured velocity (the measured pose when it is still), so that a moving
  // arm stops as fast as the servo allows instead of overshooting and coming back.
  for (int i = 0; i < n_; ++i) {
    const double v = last_.joints.velocity[i];
    brake_q_[i] = last_.joints.position[i] + v * std::abs(v) / (2.0 * p.servos[static_cast<size_t>(i)].accel_limit);
  }
  const bool asked = hold_now_ && guard_.BeginHold(last_.time_s, brake_q_);
  hold_now_ = false;
  if (asked || guard_.Update(last_.time_s, brake_q_)) {
    // The hold pose is latched once, here; the setpoint then stays on it until a new command.
    sp_start_ = guard_.Status().hold_q;
    sp_end_ = sp_start_;
    sp_k_ = sp_n_ = 1;
  }
  if (sp_k_ < sp_n_) {
    ++sp_k_;
    const double s = static_cast<double>(sp_k_) / static_cast<double>(sp_n_);
    // The last step lands exactly on the end point, with no rounding of the interpolation.
    sp_ = sp_k_ == sp_n_ ? sp_end_ : JointVector(sp_start_ + (sp_end_ - sp_start_) * s);
    sp_rate_ = (sp_end_ - sp_start_) / (static_cast<double>(sp_n_) * dt);
  } else {
    sp_ = sp_end_;
    sp_rate_.setZero();
  }
  Bullet& b = *bullet_;
  for (int i = 0; i < n_; ++i) {
    const JointServo& servo = p.servos[static_cast<size_t>(i)];
    const double q = last_.joints.position[i];
    const double qdot = last_.joints.velocity[i];
    const double cap = model_.VelocityLimits()[i];
    const double e = sp_[i] - q;
    double v = sp_rate_[i] + servo.position_gain_per_s * e;
    v = std::min(std::max(v, -cap), cap);
    // Largest speed from which braking at accel_limit, one step at a time, stops within |e|.
    const double a_dt = servo.accel_limit * dt;
    const double v_brake = a_dt * (std::sqrt(0.25 + 2.0 * std::abs(e) / (a_dt * dt)) - 0.5);
    if (e >= 0.0) {
      v = std::min(v, v_brake);
    } else {
      v = std::max(v, -v_brake);
    }
    v = std::min(std::max(v, qdot - servo.accel_limit * dt), qdot + servo.accel_limit * dt);
    v = std::min(std::max(v, -cap), cap);
    // Never drive a joint past its limits within the step.
    v = std::min(v, (model_.UpperLimits()[i] - q) / dt);
    v = std::max(v, (model_.LowerLimits()[i] - q) / dt);
    if (!std::isfinite(v)) v = 0.0;
    last_.velocity_target[i] = v;
    b.motors[static_cast<size_t>(i)]->setVelocityTarget(v, 1.0);
    b.motors[static_cast<size_t>(i)]->setMaxAppliedImpulse(effort_limit_[i] * dt);
  }
  last_.setpoint = sp_;
  last_.holding = guard_.Status().holding;
}

void World::Step() {
  StepPhysics();
  AdvanceJaw(parameters_.step_s);
}

void World::SetJawTarget(double q_rad) {
  if (std::isfinite(q_rad)) jaw_target_ = std::clamp(q_rad, parameters_.jaw.lower_rad, parameters_.jaw.upper_rad);
}

void World::AdvanceJaw(double dt_s) {
  const double max_move = parameters_.jaw.velocity_limit_rad_per_s * dt_s;
  jaw_q_ += std::clamp(jaw_target_ - jaw_q_, -max_move, max_move);
}

void World::StepPhysics() {
  Bullet& b = *bullet_;
  btMultiBody& mb = *b.body;
  ApplyServo();
  // Skin force from the state at the end of the previous step, plus the external disturbance, at the tip.
  const Vec3 f_W = last_.contact.force_on_tool_W + external_tip_force_W_;
  mb.clearForcesAndTorques();
  const int distal = n_ - 1;
  const Vec3 p_com_W = FromBt(mb.localPosToWorld(distal, btVector3(0, 0, 0)));
  const Vec3 r = last_.X_WT.translation() - p_com_W;
  mb.addLinkForce(distal, ToBt(f_W));
  mb.addLinkTorque(distal, ToBt(r.cross(f_W)));
  b.world.stepSimulation(parameters_.step_s, 0, parameters_.step_s);
  mb.forwardKinematics(b.scratch_world_to_local, b.scratch_local_origin);
  ++last_.step;
  last_.time_s = static_cast<double>(last_.step) * parameters_.step_s;
  ReadState();
}

void World::ReadState() {
  const btMultiBody& mb = *bullet_->body;
  for (int i = 0; i < n_; ++i) {
    last_.joints.position[i] = mb.getJointPos(i);
    last_.joints.velocity[i] = mb.getJointVel(i);
    last_.joints.effort[i] =
        effort_limit_[i] > 0.0 ? bullet_->motors[static_cast<size_t>(i)]->getAppliedImpulse(0) / parameters_.step_s : 0.0;
  }
  last_.X_WT = BulletToolFrame_W();
  last_.X_RT = parameters_.X_WR.inverse(Eigen::Isometry) * last_.X_WT;
  // Tip velocity from the chain's Jacobian at Bullet's joint state (the frames agree, see the tests).
  kinematics::ComputeJacobian(model_, last_.joints.position, kin_);
  const Vec3 v_R = kin_.J_T.topRows<3>() * last_.joints.velocity;
  last_.v_tip_W_m_s = parameters_.X_WR.linear() * v_R;
  last_.contact = ComputeSkinContact(parameters_.skin, last_.X_WT.translation(), last_.v_tip_W_m_s);
  const Vec3 f_on_skin_S = last_.X_WT.linear().transpose() * (-last_.contact.force_on_tool_W);
  last_.wrench_S.head<3>() = f_on_skin_S;
  last_.wrench_S.tail<3>().setZero();
}

const TickRecord& World::Tick(const kinematics::JointRef& q_cmd) {
  const CommandVerdict v = SetJointTarget(q_cmd, parameters_.steps_per_tick);
  TickWithoutCommand();
  tick_.verdict = v;
  tick_.command_given = true;
  return tick_;
}

const TickRecord& World::TickWithoutCommand() {
  const int n = parameters_.steps_per_tick;
  double f_min = 0.0, f_max = 0.0, pen_max = 0.0, ft_max = 0.0;
  for (int s = 0; s < n; ++s) {
    StepPhysics();
    const double f = last_.contact.normal_force_n;
    tick_.wrench_S[static_cast<size_t>(s)] = last_.wrench_S;
    tick_.normal_force_n[static_cast<size_t>(s)] = f;
    f_min = s == 0 ? f : std::min(f_min, f);
    f_max = s == 0 ? f : std::max(f_max, f);
    pen_max = std::max(pen_max, last_.contact.penetration_m);
    ft_max = std::max(ft_max, last_.contact.tangential_force_n);
  }
  ++tick_.tick;
  tick_.time_s = last_.time_s;
  tick_.samples_n = n;
  tick_.normal_force_min_n = f_min;
  tick_.normal_force_max_n = f_max;
  tick_.normal_force_end_n = last_.contact.normal_force_n;
  tick_.tangential_force_max_n = ft_max;
  tick_.penetration_end_m = last_.contact.penetration_m;
  tick_.penetration_max_m = pen_max;
  tick_.joints = last_.joints;
  tick_.X_WT = last_.X_WT;
  tick_.X_RT = last_.X_RT;
  for (int i = 0; i < n_; ++i) tick_.X_WL[static_cast<size_t>(i)] = BulletLinkFrame_W(i);
  tick_.verdict = CommandVerdict::kAccepted;
  tick_.command_given = false;
  tick_.guard = guard_.Status();
  tick_.force_guard = force_guard_.Status();
  AdvanceJaw(parameters_.step_s * n);
  return tick_;
}

bool World::ResetJointState(const kinematics::JointRef& q) {
  if (!kinematics::WithinLimits(model_, q)) return false;
  Bullet& b = *bullet_;
  for (int i = 0; i < n_; ++i) {
    b.body->setJointPos(i, q[i]);
    b.body->setJointVel(i, 0.0);
  }
  b.body->forwardKinematics(b.scratch_world_to_local, b.scratch_local_origin);
  sp_start_ = q;
  sp_end_ = q;
  sp_ = q;
  sp_rate_.setZero();
  sp_k_ = sp_n_ = 1;
  guard_.Restart(last_.time_s);
  ReadState();
  return true;
}

void World::SetExternalTipForce(const Vec3& f_W) {
  if (f_W.allFinite()) external_tip_force_W_ = f_W;
}

bool World::SetMotorEffortLimit(int joint, double effort_limit) {
  if (joint < 0 || joint >= n_ || !std::isfinite(effort_limit) || effort_limit < 0.0) return false;
  effort_limit_[joint] = effort_limit;
  return true;
}

Pose World::BulletLinkFrame_W(int i) const {
  const btMultiBody& mb = *bullet_->body;
  Pose X = Pose::Identity();
  if (i < 0 || i >= n_) return X;
  btMatrix3x3 identity;
  identity.setIdentity();
  X.linear() = FromBt(mb.localFrameToWorld(i, identity));
  X.translation() = FromBt(mb.localPosToWorld(i, ToBt(-bullet_->com_L_m[static_cast<size_t>(i)])));
  return X;
}

Pose World::BulletToolFrame_W() const { return BulletLinkFrame_W(n_ - 1) * model_.ToolTransform(); }

}  // namespace hfv::sim
