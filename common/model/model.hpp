// The bridge from a validated system config (hfv/config/system.proto) to the parameter structs of the
// libraries, so that every service builds its models from the same values: the PSM and ECM chains, the
// camera pose and intrinsics, the hybrid and home laws' parameters, the IK options, the scene geometry
// (RCM pose, spot frames, landmark quadrilateral, home pose), and a Scene that bundles them, built once and
// validated.
//
// The config is the source of the kinematics (docs/METHOD.md §Facts gives its tables); the factories of
// kinematics/dvrk_models.hpp and the Default*() functions of the other libraries are test fixtures that the
// shipped default config must equal (model_test checks it).
//
// Frames (docs/METHOD.md §Frames): world W (z up, skin top at z = 0), RCM frame R (PSM base), tool tip T, ECM base E,
// camera C (OpenCV optical), landmark plate P (T moved by the marker height along -z_T, same axes), spot
// frame S_i (the tool pose at touchdown on spot i: origin at the spot centre, z into the skin).
//
// Errors: every function takes a System that passed hfv::config's validation (LoadSystemConfig or
// ValidateSystemOrThrow) and throws hfv::config::ConfigError when a library rejects a value, with one issue
// whose field_path is the config field (e.g. "controller.approach_zone_m") and whose message carries the
// library's own reason. The error's File() is "profile '<name>'"; LoadScene replaces it by the file path.
//
// Not real-time safe: everything here allocates and may throw; call it at configure time.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "camera/pinhole.hpp"
#include "config/system_config.hpp"
#include "control/home_law.hpp"
#include "control/hybrid_law.hpp"
#include "ecm/view_law.hpp"
#include "frames/frames.hpp"
#include "ik/ik.hpp"
#include "kinematics/dh_chain.hpp"
#include "surface/surface.hpp"

namespace hfv::model {

// ----- kinematics -------------------------------------------------------------------------------------------

/// PSM chain (name "psm"): psm.joints (modified DH, joint limits, velocity caps), psm.x_6t as the tool
/// transform X_NT, psm.jaw (limits, velocity cap). theta_rad of the prismatic joint is 0 (the schema has no
/// field for it: the dVRK's is 0); its d_m must be 0 (its fixed d is its offset). Effort limits are the sim's.
kinematics::ChainParameters MakePsmParameters(const config::System& system);

/// ECM chain (name "ecm"): ecm.joints, with the camera mount ecm.x_kc as the tool transform, so that the
/// chain's tool frame is the camera C. No jaw.
kinematics::ChainParameters MakeEcmParameters(const config::System& system);

/// ecm.joint_positions: the held ECM joint values [rad, rad, m, rad].
kinematics::JointVector MakeEcmJointPositions(const config::System& system);

/// X_WR = psm.x_wr and X_WE = ecm.x_we.
frames::Pose MakeX_WR(const config::System& system);
frames::Pose MakeX_WE(const config::System& system);

/// The camera pose in the world: X_WC = X_WE * FK_ecm(ecm.joint_positions) (tool frame = camera mount).
frames::Pose MakeX_WC(const config::System& system);

// ----- sensors and laws -------------------------------------------------------------------------------------

/// Pinhole intrinsics from the camera section (validated by camera::ValidateIntrinsics).
camera::Intrinsics MakeIntrinsics(const config::System& system);

/// Control period [s]: sim.physics_step_s * sim.steps_per_tick.
double MakeTick_s(const config::System& system);

/// HybridParams from the controller section (field map in system.proto's Controller comments), task.f_d_n as
/// f_d_S = (0, 0, f_d, 0, 0, 0), tick from MakeTick_s, X_TS = identity (the sensor frame is the tip frame,
/// docs/METHOD.md §Law). force_mode NONE (vision only) becomes the library's proportional mode with C_S = 0.
/// Validated by control::ValidateHybridParams. controller.use_sensor_to_camera_transform becomes
/// HybridParams::use_sensor_to_camera_transform (false: the report's "no W", parity profile only).
control::HybridParams MakeHybridParams(const config::System& system);

/// HomeParams: controller.home_gain_h and the same step limits as the hybrid law. Validated.
control::HomeParams MakeHomeParams(const config::System& system);

enum class IkMode {
  kConverge,    ///< ik::Solve each tick, with options.gain = alpha (all equal)
  kSingleStep,  ///< ik::StepOnce each tick with the per-joint alpha (seed parity)
};

/// What hfv-ik needs from the ik section.
struct IkConfig {
  IkMode mode = IkMode::kConverge;
  ik::IkOptions options;          ///< validated; displacement_cap_tick_s = tick if enforce_velocity_limits
  kinematics::JointVector alpha;  ///< ik.alpha, size 6 (StepOnce's per-joint gains)
};

/// IkOptions and mode from the ik section; in CONVERGE mode all alpha entries must be equal (the solver's
/// scalar gain). stall_iterations and stall_improvement keep the library's defaults (solver internals, not
/// in the config).
IkConfig MakeIkConfig(const config::System& system);

// ----- scene geometry ---------------------------------------------------------------------------------------

/// X_WS_i of every spot in visiting order (config::SpotFrames): at touchdown the tool frame T equals S_i.
std::vector<frames::Pose> MakeSpotFrames(const config::System& system);

/// The landmark quadrilateral (landmarks section).
struct LandmarkGeometry {
  std::array<frames::Vec3, 4> corners_P;  ///< in the plate frame P (z = 0) and, for the skin quartets, in S_i [m]
  double sphere_radius_m = 0.0;
  double marker_height_m = 0.0;       ///< true height of the plate above the tip (what the sim builds) [m]
  double told_marker_height_m = 0.0;  ///< height the camera service is told for s_d [m]

  /// End-effector landmark centres in the tool frame T for a plate `height_m` above the tip:
  /// corners_P - (0, 0, height_m).
  std::array<frames::Vec3, 4> CornersInTool(double height_m) const;
  /// Skin quartet centres of a spot in W: X_WS * corners_P.
  std::array<frames::Vec3, 4> SkinCornersInWorld(const frames::Pose& X_WS) const;
};
LandmarkGeometry MakeLandmarkGeometry(const config::System& system);

/// The true scene: the skin's surface, the spot frames on it and the skin quartets' sphere centres resting on
/// it. hfv-sim builds it and the judge grades against it; the services that control the arm are not told it.
struct TrueScene {
  surface::Surface surface;
  std::vector<frames::Pose> X_WS;                      ///< spot frames in visiting order (on the surface)
  std::vector<std::array<frames::Vec3, 4>> spheres_W;  ///< skin quartet sphere centres per spot [m]
};
/// Throws config::ConfigError naming skin when the surface is rejected.
TrueScene MakeTrueScene(const config::System& system, const LandmarkGeometry& landmarks);

// ----- the bundle -------------------------------------------------------------------------------------------

/// What most services need, built once from one config and validated: the chain models, the camera pose, the
/// laws' parameters (validated as HybridLaw / HomeLaw would), the IK config, the home pose and the scene
/// geometry. Plain data after construction; copyable.
struct Scene {
  /// Builds and validates everything; throws config::ConfigError naming the config field (see above), also
  /// when the home pose (home.x_rt) is out of reach of the PSM.
  explicit Scene(const config::System& system);

  std::string name;  ///< the profile name (system.name)
  kinematics::ChainModel psm;
  kinematics::ChainModel ecm;
  kinematics::JointVector q_ecm;  ///< held ECM joint values (the start pose when the ECM moves)
  bool ecm_moves = false;         ///< ecm_view.enabled: hfv-ecm commands the ECM, the camera pose is per image
  /// hfv-ecm's view law (MakeEcmViewLawParams), validated whenever the config has an ecm_view block, enabled or
  /// not, so that a bad value fails every service at start; the law's defaults when there is no block.
  ecm::EcmViewLawParams ecm_view;
  frames::Pose X_WR;              ///< RCM (PSM base) in the world
  frames::Pose X_WE;              ///< ECM base in the world
  frames::Pose X_WC;              ///< camera in the world
  frames::Pose X_RC;              ///< camera in the RCM frame (true: what the sim renders from)
  frames::Pose X_RC_told;         ///< the camera pose in R hfv-controller is told: X_RC * ecm.told_camera_error
  frames::Pose X_EC0;             ///< the camera in the ECM base at q_ecm (FK of the ECM chain with ecm.x_kc)
  camera::Intrinsics intrinsics;
  double tick_s = 0.0;
  control::HybridParams hybrid;
  control::HomeParams home;
  IkConfig ik;
  kinematics::JointVector q_home;  ///< home joint values (home.joint_positions, or IK of home.x_rt)
  frames::Pose X_RT_home;          ///< home tool pose in R (FK of q_home)
  std::vector<frames::Pose> X_WS;  ///< spot frames in visiting order (= truth.X_WS)
  LandmarkGeometry landmarks;
  TrueScene truth;

  /// The camera pose in R as the services are told it, with the ECM's camera measured at X_EC (ECM/measured_cp):
  /// X_RC_told X_EC0^-1 X_EC (the told calibration carried by the encoders). X_RC_told itself, bit for bit, when
  /// X_EC equals X_EC0.
  frames::Pose ToldCameraInR(const frames::Pose& X_EC) const;

  /// Tool pose in R at touchdown on spot i: X_WR^-1 X_WS_i. Precondition: i < X_WS.size().
  frames::Pose X_RT_touchdown(size_t i) const;
};

/// A moving endoscope: the ECM joints from q (yaw and pitch only; insertion and roll held) that put p_W on the
/// optical axis (Gauss-Newton with a numerical Jacobian, within the joint limits); X_WE the ECM base in W, ecm
/// its chain with the camera mount. False when none is found.
bool AimEcmAt(const kinematics::ChainModel& ecm, const frames::Pose& X_WE, kinematics::JointVector q,
              const frames::Vec3& p_W, kinematics::JointVector* out);

/// LoadSystemConfig(path), then Scene; any error is a config::ConfigError naming the file.
Scene LoadScene(const std::string& path);

}  // namespace hfv::model
