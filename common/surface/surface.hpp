// The true skin surface of a scene: a tilted plane, a horizontal cylinder (convex side up) or a smooth height
// field (Gaussian bumps and dents on a horizontal plane). The sim's contact law, its renderer, the spot frames
// and the judge all read the geometry from here; the services that control the arm never see it.
//
// Frames and units: world W (z up), metres. "Outward" is the side of the skin that faces the air (the
// camera and the tool come from there); "inward" points into the tissue. Every shape is a graph over the
// world x-y plane within its footprint (the skin's rectangle), so "the surface point above (x, y)" is unique.
//
// Real-time safety: construction validates and may throw std::invalid_argument naming the field, its value and
// what was expected; every query allocates nothing and never throws. A non-finite query gives ok = false.
#pragma once

#include <array>

#include "frames/frames.hpp"

namespace hfv::surface {

enum class Shape { kPlane, kCylinder, kHeightField };

/// A Gaussian bump (amplitude > 0) or dent (< 0) of a height field: amplitude * exp(-r^2 / (2 width^2)), r the
/// horizontal distance from the centre.
struct Bump {
  double centre_x_m = 0.0;
  double centre_y_m = 0.0;
  double amplitude_m = 0.0;  ///< |a| <= 6 mm
  double width_m = 0.02;     ///< the Gaussian's sigma, >= 15 mm (keeps the surface smooth at the tool's scale)
};

constexpr int kMaxBumps = 4;

struct SurfaceParameters {
  Shape shape = Shape::kPlane;
  /// Reference point: the plane passes through (ref_x, ref_y, ref_z); the cylinder's crest line passes through
  /// it; the height field's base plane is z = ref_z (ref_x, ref_y unused there).
  double ref_x_m = 0.0;
  double ref_y_m = 0.0;
  double ref_z_m = 0.0;
  /// Plane: the outward normal tilted from +z_W by tilt_rad (<= 30 deg) towards the horizontal direction
  /// (cos azimuth, sin azimuth, 0).
  double tilt_rad = 0.0;
  double tilt_azimuth_rad = 0.0;
  /// Cylinder: radius (30-150 mm) and the horizontal direction of its axis (cos azimuth, sin azimuth, 0).
  double radius_m = 0.06;
  double axis_azimuth_rad = 0.0;
  /// Height field: up to kMaxBumps bumps or dents on the base plane.
  std::array<Bump, kMaxBumps> bumps{};
  int num_bumps = 0;

  /// Throws std::invalid_argument naming the field, the value and what was expected.
  void Validate() const;
};

/// A point of the surface with its outward unit normal.
struct SurfacePoint {
  bool ok = false;
  frames::Vec3 point_W = frames::Vec3::Zero();
  frames::Vec3 normal_W = frames::Vec3::UnitZ();  ///< outward unit normal
};

/// The closest surface point to a query point, and the query's signed distance along the normal there
/// (> 0 outside, in the air; < 0 inside the tissue: the penetration is its negative).
struct Closest {
  bool ok = false;
  frames::Vec3 point_W = frames::Vec3::Zero();
  frames::Vec3 normal_W = frames::Vec3::UnitZ();
  double signed_distance_m = 0.0;
};

class Surface {
 public:
  /// Validates the parameters (SurfaceParameters::Validate).
  explicit Surface(const SurfaceParameters& p);
  /// The plane z = 0 with its normal +z_W.
  Surface();

  const SurfaceParameters& Parameters() const { return p_; }

  /// Height of the surface above the world point (x, y) [m] and the surface point there with its normal.
  /// ok = false only for a non-finite query or, for the cylinder, beyond its sides (|lateral| >= radius).
  SurfacePoint Above(double x_m, double y_m) const;

  /// Closest point of the surface to p_W (for the height field: Gauss-Newton from the point above p_W, which
  /// converges in a few iterations on surfaces this smooth; accurate to < 1e-9 m within 10 mm of the surface).
  Closest Nearest(const frames::Vec3& p_W) const;

  /// First intersection of the ray origin_W + t dir_W (dir_W need not be unit), t in (t_min, t_max), with the
  /// outward side of the surface: *t and the outward normal there. False if none.
  bool Raycast(const frames::Vec3& origin_W, const frames::Vec3& dir_W, double t_min, double t_max, double* t,
               frames::Vec3* normal_W) const;

  /// The surface's slope at (x, y): unit tangent of the surface curve that runs above the horizontal direction
  /// (dx, dy) (not necessarily unit) through (x, y). Falls back on (dx, dy, 0) normalised if the point is not on
  /// the surface.
  frames::Vec3 TangentAlong(double x_m, double y_m, double dx, double dy) const;

 private:
  struct Curvature {  // second derivatives of the height field
    double hxx = 0.0, hxy = 0.0, hyy = 0.0;
  };
  double HeightField(double x, double y, double* dh_dx, double* dh_dy, Curvature* second = nullptr) const;

  SurfaceParameters p_;
  frames::Vec3 plane_normal_W_ = frames::Vec3::UnitZ();
  frames::Vec3 axis_W_ = frames::Vec3::UnitX();      // cylinder axis direction (horizontal, unit)
  frames::Vec3 lateral_W_ = frames::Vec3::UnitY();   // z x axis: horizontal, across the axis
  frames::Vec3 axis_point_W_ = frames::Vec3::Zero(); // a point on the cylinder's axis
  double max_height_m_ = 0.0;                        // height-field bounds above / below ref_z
  double min_height_m_ = 0.0;
};

}  // namespace hfv::surface
