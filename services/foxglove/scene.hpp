// What hfv-foxglove draws in Foxglove's 3D panel, built from the system config (the same scene the sim builds,
// model::Scene) and the live joint state, spot colours and filtered wrench:
//   foxglove.SceneUpdate entities, all in the world frame W:
//     "skin"        the true skin surface as a triangle mesh over its footprint (static);
//     "spot_frames" each spot frame S_i as three axis lines x red, y green, z blue (static; z points into the
//                   skin, as in docs/ARCHITECTURE.md);
//     "arm"         the instrument from the RCM through the wrist pitch and yaw axes to the tip (cylinders from
//                   FK of the measured joints), with a line through every link frame origin;
//     "landmarks"   the skin quartets' spheres in their status colours (idle, target, done: landmarks.colours)
//                   and the end-effector quartet on its plate in its own colour;
//     "force"       the filtered contact force (PSM1/body/measured_cf, the wrench the tool exerts on the skin,
//                   sensor frame S = T) as an arrow from the tip, 20 mm per N (none below 0.02 N);
//     "endoscope"   the ECM at its measured pose (ECM/measured_cp, X_EC): its shaft as a cylinder from 0.1 m
//                   outside its base E (the ECM's RCM) to the camera C, and the camera's view frustum (the image
//                   corners through the intrinsics, out to kFrustumDepth_m along z_C).
//   foxglove.FrameTransforms: W -> R (psm.x_wr), W -> E (ecm.x_we), E -> C (ECM/measured_cp; the config's held
//     pose until the first sample), R -> T (FK of the measured joints), W -> S1..Sn (the spot frames).
// Not real-time safe (allocates); the bridge calls it at the rate the client asked for.
#pragma once

#include <array>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "config/system_config.hpp"
#include "frames/frames.hpp"
#include "kinematics/dh_chain.hpp"
#include "model/model.hpp"

namespace hfv::foxglove {

/// The live inputs of a scene update.
struct SceneInputs {
  std::vector<double> q;              ///< measured joints (the PSM's 6 and the jaw, or the first 6)
  std::vector<uint32_t> spot_status;  ///< hfv::msg::SPOT_* per spot (missing entries: idle)
  bool have_force = false;
  frames::Vec3 force_S = frames::Vec3::Zero();  ///< [N], sensor frame S (= T)
  bool have_camera = false;                     ///< X_EC holds an ECM/measured_cp sample
  frames::Pose X_EC = frames::Pose::Identity();  ///< the camera in the ECM base
};

class SceneBuilder {
 public:
  /// Throws config::ConfigError (through model::Scene) when the config does not build a scene.
  explicit SceneBuilder(const config::System& system);

  /// The static entities (skin, spot frames).
  nlohmann::json StaticUpdate(int64_t stamp_ns) const;
  /// The live entities (arm, landmarks, force, endoscope); no arm when q is not finite or too short.
  nlohmann::json LiveUpdate(int64_t stamp_ns, const SceneInputs& in) const;
  /// Every frame transform (R -> T only when in.q is usable; E -> C from in.X_EC when in.have_camera).
  nlohmann::json Transforms(int64_t stamp_ns, const SceneInputs& in) const;

  /// The camera in W that the scene draws: X_WE X_EC (the measured X_EC, else the config's held pose X_EC0;
  /// also X_EC0 when the measured one is not finite).
  frames::Pose CameraInWorld(const SceneInputs& in) const;
  /// How far out along z_C the frustum is drawn [m] (inside the working distance, 0.05-0.15 m).
  static constexpr double kFrustumDepth_m = 0.05;
  /// The drawn endoscope shaft's diameter [m] (the dVRK Classic's 8.5 mm scope; no config field).
  static constexpr double kEndoscopeDiameter_m = 0.0085;

  /// Tool pose and link frame origins in W for q (false when q is not usable): what "arm" draws.
  bool ArmPoints(const std::vector<double>& q, frames::Pose* X_WT, std::vector<frames::Vec3>* points_W) const;
  /// Sphere centres of the skin quartets in W, per spot.
  const std::vector<std::array<frames::Vec3, 4>>& SkinSpheres() const { return scene_.truth.spheres_W; }
  size_t SpotCount() const { return scene_.X_WS.size(); }

 private:
  /// X_EC as drawn: the measured one when present and finite, else X_EC0.
  frames::Pose CameraInBase(const SceneInputs& in) const;
  nlohmann::json Endoscope(int64_t stamp_ns, const SceneInputs& in) const;

  model::Scene scene_;
  double skin_centre_x_ = 0, skin_centre_y_ = 0, skin_size_x_ = 0, skin_size_y_ = 0;
  double shaft_radius_ = 0.004;
  std::array<double, 3> colour_ee_{}, colour_idle_{}, colour_target_{}, colour_done_{};
};

}  // namespace hfv::foxglove
