// The plate's roll about the spot normal, chosen so that the camera sees every plate sphere whole near touchdown.
//
// With the tool axis along the normal, the roll about it is free for the task, but not for the camera: seen from
// the endoscope, the shaft and the bent wrist can cover a plate sphere just before contact (on a surface tilted
// toward the camera the view runs nearly along the tool). ChoosePlateRoll tries rolls about the estimated spot
// normal, places the instrument for each (IK of the PSM with the tip on the spot and 4 and 10 mm above it along
// the normal, from the measured joints) and measures, in the image, each plate sphere's smallest gap to the
// instrument in front of it. It keeps the spot frame's own roll when every sphere clears the instrument (by
// keep_px), and otherwise the nearest roll that clears it by the wider clear_px (a roll is taken for its
// margin): all four spheres if it can, else three and the fourth wholly hidden (the camera tracks the plate
// through one lost sphere). The check covers touchdown, not the whole way there: a retry of a spot whose plate
// was lost on the way is given the failed roll to avoid (PlateRollParams::avoid_rad).
//
// Everything it uses is told or estimated (camera intrinsics and the told camera pose, the landmark pattern,
// the PSM's kinematics and shaft diameter, the camera's estimate of the spot frame), never the true scene.
// Frames: R the RCM frame, C the camera, S the spot frame (z into the skin), T the tool tip (T = S turned by
// the roll at touchdown). Not real-time: it solves IK once per candidate; call it once per spot.
#pragma once

#include <array>
#include <limits>

#include "camera/pinhole.hpp"
#include "control/spot_frame.hpp"
#include "frames/frames.hpp"
#include "kinematics/dh_chain.hpp"

namespace hfv::control {

struct PlateRollParams {
  int candidates = 36;        ///< rolls tried, evenly over a turn (the spot frame's own roll is one of them)
  double keep_px = 0.5;       ///< the spot frame's own roll stays when its smallest gap is at least this [px]
  double clear_px = 3.0;      ///< another roll counts as clear for a sphere with at least this gap [px]
  double shaft_radius_m = 0.004;  ///< the instrument's shaft and wrist; the jaw is drawn a third as thick
  /// A roll not to choose again (NaN: none), e.g. the one with which a first attempt lost the plate on the way:
  /// candidates within avoid_within_rad of it are skipped.
  double avoid_rad = std::numeric_limits<double>::quiet_NaN();
  double avoid_within_rad = 0.6;
};

struct PlateRollChoice {
  bool ok = false;           ///< at least one candidate could be placed and projected
  double roll_rad = 0.0;     ///< about the spot's z, in (-pi, pi]
  double gap_px = 0.0;       ///< the chosen roll's smallest gap
  double gap_at_zero_px = 0.0;  ///< the spot frame's own roll's smallest gap (-inf when it could not be placed)
  int clear_spheres = 0;     ///< plate spheres whose gap is at least clear_px at the chosen roll
};

/// Per plate sphere (pattern order): its gap [px] (-inf when it or the placement could not be made) and its
/// image radius [px]. A gap of -2 radii or less: the sphere is wholly hidden.
struct PlateView {
  std::array<double, 4> gap_px{};
  std::array<double, 4> radius_px{};
};

/// Each plate sphere's smallest image gap [px] to the instrument in front of it (the distance between their
/// images, negative when they overlap), with the tip at X_RT (plate told_marker_height_m above the tip along
/// -z_T), the instrument placed by IK from q_seed. All -inf if the IK does not reach X_RT.
PlateView PlateGapPx(const camera::PinholeCamera& camera, const frames::Pose& X_RC, const SpotPattern& pattern,
                     const kinematics::ChainModel& psm, const kinematics::JointRef& q_seed, const frames::Pose& X_RT,
                     const PlateRollParams& params);

/// The roll to suture spot X_CS with (see above). q_seed: the measured joints.
PlateRollChoice ChoosePlateRoll(const camera::PinholeCamera& camera, const frames::Pose& X_RC,
                                const frames::Pose& X_CS, const SpotPattern& pattern,
                                const kinematics::ChainModel& psm, const kinematics::JointRef& q_seed,
                                const PlateRollParams& params);

/// Where to step the tool when the camera cannot see the target quartet, perhaps behind the instrument: X_RT
/// moved by step_m across the view (perpendicular to the tool axis and to the camera's line of sight to the tip),
/// to the side that brings the tip's image nearer the image centre, or the other side when `other_side`.
frames::Pose LookAsidePose(const camera::PinholeCamera& camera, const frames::Pose& X_RC, const frames::Pose& X_RT,
                           double step_m, bool other_side);

/// X_AS turned about its own z by roll_rad.
frames::Pose RollAboutZ(const frames::Pose& X_AS, double roll_rad);

}  // namespace hfv::control
