#include "sim/skin.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>

namespace hfv::sim {
namespace {

void Require(bool ok, const char* field, double actual, const char* expected) {
  if (ok) return;
  std::ostringstream os;
  os << "SkinParameters." << field << " = " << actual << ", expected " << expected;
  throw std::invalid_argument(os.str());
}

}  // namespace

void SkinParameters::Validate() const {
  Require(std::isfinite(stiffness_n_per_m) && stiffness_n_per_m > 0.0, "stiffness_n_per_m", stiffness_n_per_m,
          "finite and > 0");
  Require(std::isfinite(damping_n_s_per_m) && damping_n_s_per_m >= 0.0, "damping_n_s_per_m", damping_n_s_per_m,
          "finite and >= 0");
  Require(std::isfinite(friction_coefficient) && friction_coefficient >= 0.0, "friction_coefficient",
          friction_coefficient, "finite and >= 0");
  Require(std::isfinite(friction_regularisation_m_s) && friction_regularisation_m_s > 0.0,
          "friction_regularisation_m_s", friction_regularisation_m_s, "finite and > 0");
  Require(std::isfinite(center_x_m), "center_x_m", center_x_m, "finite");
  Require(std::isfinite(center_y_m), "center_y_m", center_y_m, "finite");
  Require(std::isfinite(size_x_m) && size_x_m > 0.0, "size_x_m", size_x_m, "finite and > 0");
  Require(std::isfinite(size_y_m) && size_y_m > 0.0, "size_y_m", size_y_m, "finite and > 0");
  Require(std::isfinite(thickness_m) && thickness_m > 0.0, "thickness_m", thickness_m, "finite and > 0");
}

SkinContact ComputeSkinContact(const SkinParameters& skin, const frames::Vec3& p_W, const frames::Vec3& v_W) {
  SkinContact c;
  const surface::Closest on = skin.surface.Nearest(p_W);
  if (!on.ok) return c;
  const bool inside = std::abs(on.point_W.x() - skin.center_x_m) <= 0.5 * skin.size_x_m &&
                      std::abs(on.point_W.y() - skin.center_y_m) <= 0.5 * skin.size_y_m;
  if (!inside) return c;
  c.surface_point_W = on.point_W;
  c.normal_W = on.normal_W;
  const double penetration_m = -on.signed_distance_m;
  // Written so that a NaN position or velocity gives no contact and no force.
  if (!(penetration_m > 0.0 && penetration_m <= skin.thickness_m) || !v_W.allFinite()) return c;
  const frames::Vec3& n = on.normal_W;
  c.in_contact = true;
  c.penetration_m = penetration_m;
  c.penetration_rate_m_s = -v_W.dot(n);
  c.normal_force_n =
      std::max(0.0, skin.stiffness_n_per_m * penetration_m + skin.damping_n_s_per_m * c.penetration_rate_m_s);
  const frames::Vec3 v_t = v_W - v_W.dot(n) * n;
  const double scale = skin.friction_coefficient * c.normal_force_n /
                       std::sqrt(v_t.squaredNorm() + skin.friction_regularisation_m_s * skin.friction_regularisation_m_s);
  c.tangential_force_n = scale * v_t.norm();
  c.force_on_tool_W = c.normal_force_n * n - scale * v_t;
  return c;
}

}  // namespace hfv::sim
