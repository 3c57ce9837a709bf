// The system config (hfv/config/system.proto): loading with its cross-field checks, and conversions of its
// geometric fields to Eigen. Configure-time only (allocates, throws ConfigError).
#pragma once

#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "config/config.hpp"
#include "hfv/config/system.pb.h"
#include "surface/surface.hpp"

namespace hfv::config {

/// Cross-field checks of a System that the schema cannot express: joint limits ordered and holding the
/// configured values, rotations orthonormal, f_d < f_warn < f_max, 4 landmark corners forming a quadrilateral
/// without rotational or mirror symmetry, spots (at most 8) inside the skin and apart, marker height above the
/// deepest expected penetration, loop-gain bounds of docs/METHOD.md §Gain, clock and filter consistency.
/// Precondition: the schema rules hold (ValidateAgainstSchema found nothing).
void CheckSystem(const System& system, IssueList& issues);

/// Loads and validates a system config file (schema rules, then CheckSystem). Throws ConfigError.
System LoadSystemConfig(const std::string& path);

/// LoadSystemConfig on text already in memory; `file_name` names it in the issues. Throws ConfigError.
System ParseSystemConfig(const std::string& text, const std::string& file_name);

/// Schema rules plus CheckSystem on a System built or modified in code (e.g. a test that changes the skin
/// stiffness); throws ConfigError naming origin, without line numbers.
void ValidateSystemOrThrow(const System& system, const std::string& origin);

/// The pose as an isometry (quaternion normalised). Precondition: validated.
Eigen::Isometry3d ToIsometry(const Pose& pose);

/// Not errors but worth saying: what would fail elsewhere in the range the bar covers (e.g. a marker height
/// that a softer skin than this scene's would reach). One sentence each, naming the field.
std::vector<std::string> SystemWarnings(const System& system);

/// The skin's true surface (skin.plane, skin.cylinder or skin.height_field) as hfv::surface parameters, its
/// reference point at skin.centre. Precondition: validated.
surface::SurfaceParameters SkinSurface(const Skin& skin);

/// X_WS_i for every spot in visiting order, on the skin's surface: origin on the surface above the layout's x-y
/// point, z the inward local normal, x the surface tangent at tool_yaw_rad (+ the line's turn) from x_W (see
/// SpotLayout in system.proto). Precondition: validated (spots above the surface).
std::vector<Eigen::Isometry3d> SpotFrames(const SpotLayout& layout, const Skin& skin);

/// How many spots the layout has (a line's or an arc's count, a list's length).
size_t SpotCount(const SpotLayout& layout);

/// The landmark corners in the plate frame P (z = 0 there), as 3-vectors [m].
std::vector<Eigen::Vector3d> CornerPoints(const Landmarks& landmarks);

/// Smallest, over the 23 non-identity orderings of the four corners, of the largest change of a pairwise
/// distance [m]: 0 for a quadrilateral with any rotational or mirror symmetry (whose order is ambiguous).
double QuadrilateralAsymmetry(const std::vector<Eigen::Vector3d>& corners);

/// Smallest asymmetry accepted by CheckSystem [m]: 0.5 mm, 4 px at 0.1 m with f = 800 px.
constexpr double kMinQuadrilateralAsymmetryM = 0.5e-3;

}  // namespace hfv::config
