// The skin's explicit contact law (Bullet's own contact stiffness is linear only while the penetration stays
// below ~0.8 of the colliding sphere's radius, so the spring is modelled here instead).
//
// Geometry: the skin's surface (hfv::surface: a tilted plane, a cylinder or a height field) over a footprint,
// centred at (center_x_m, center_y_m) and size_x_m by size_y_m in the world's x-y plane, thickness_m deep along
// the local normal. Only one point contacts it: the tool tip (the origin of the tool frame T). With q the
// surface point closest to the tip and n the outward normal there, the penetration is pen = -(p - q) . n; the
// tip is in contact when q lies inside the footprint and 0 < pen <= thickness_m.
//
// Force on the tool (world axes, N), when in contact:
//   normal     f_n = max(0, k * pen + c * pen_rate) along n     (unilateral: never pulls the tool in)
//   tangential f_t = -mu * f_n * v_t / sqrt(|v_t|^2 + v_reg^2)   (regularised Coulomb, |f_t| < mu f_n)
// with pen_rate = -v . n the rate of penetration and v_t = v - (v . n) n the tip velocity in the tangent plane.
//
// Real-time safety: ComputeSkinContact allocates nothing and never throws. Validate() throws.
#pragma once

#include "frames/frames.hpp"
#include "surface/surface.hpp"

namespace hfv::sim {

struct SkinParameters {
  double stiffness_n_per_m = 500.0;        ///< k, > 0 (docs/METHOD.md §Facts: 200..2000, default 500)
  double damping_n_s_per_m = 2.0;          ///< c, >= 0 (docs/METHOD.md §Facts: 1..5, default 2)
  double friction_coefficient = 0.3;       ///< mu, >= 0 (a scene parameter)
  double friction_regularisation_m_s = 2e-3;  ///< v_reg, > 0: tangential speed below which friction is ~viscous
  double center_x_m = 0.0;                 ///< centre of the footprint, world x
  double center_y_m = 0.0;                 ///< centre of the footprint, world y
  double size_x_m = 0.2;                   ///< footprint along world x, > 0
  double size_y_m = 0.2;                   ///< footprint along world y, > 0
  double thickness_m = 0.05;               ///< depth along the normal, > 0: below it the point is out of contact
  surface::Surface surface;                ///< the skin's surface (default: the plane z = 0)

  /// Throws std::invalid_argument naming the field, the actual and the expected value.
  void Validate() const;
};

struct SkinContact {
  bool in_contact = false;
  double penetration_m = 0.0;          ///< depth of the tip below the surface along its normal, >= 0 (0 out of contact)
  double penetration_rate_m_s = 0.0;   ///< d(penetration)/dt, 0 out of contact
  double normal_force_n = 0.0;         ///< f_n >= 0: the true normal force
  double tangential_force_n = 0.0;     ///< |f_t|
  frames::Vec3 force_on_tool_W = frames::Vec3::Zero();  ///< f_n n + f_t: the skin's force on the tool, world axes [N]
  /// The surface point closest to the tip and its outward normal (set whenever the tip is over the footprint,
  /// in contact or not).
  frames::Vec3 surface_point_W = frames::Vec3::Zero();
  frames::Vec3 normal_W = frames::Vec3::UnitZ();
};

/// Contact at the tool tip from its position p_W [m] and velocity v_W [m/s] in the world. Real-time safe.
SkinContact ComputeSkinContact(const SkinParameters& skin, const frames::Vec3& p_W, const frames::Vec3& v_W);

}  // namespace hfv::sim
