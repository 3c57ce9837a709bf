#include "surface/surface.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

namespace hfv::surface {
namespace {

using frames::Vec3;

constexpr double kPi = 3.14159265358979323846;

void Require(bool ok, const char* field, double actual, const char* expected) {
  if (ok) return;
  std::ostringstream os;
  os << "SurfaceParameters." << field << " = " << actual << ", expected " << expected;
  throw std::invalid_argument(os.str());
}

}  // namespace

void SurfaceParameters::Validate() const {
  Require(std::isfinite(ref_x_m) && std::isfinite(ref_y_m) && std::isfinite(ref_z_m), "ref_*_m",
          ref_x_m + ref_y_m + ref_z_m, "finite");
  switch (shape) {
    case Shape::kPlane:
      Require(std::isfinite(tilt_rad) && tilt_rad >= 0.0 && tilt_rad <= kPi / 6.0 + 1e-4, "tilt_rad", tilt_rad,
              "in [0, pi/6] (at most 30 degrees from vertical)");
      Require(std::isfinite(tilt_azimuth_rad), "tilt_azimuth_rad", tilt_azimuth_rad, "finite");
      break;
    case Shape::kCylinder:
      Require(std::isfinite(radius_m) && radius_m >= 0.03 - 1e-12 && radius_m <= 0.15 + 1e-12, "radius_m", radius_m,
              "in [0.03, 0.15] m");
      Require(std::isfinite(axis_azimuth_rad), "axis_azimuth_rad", axis_azimuth_rad, "finite");
      break;
    case Shape::kHeightField:
      Require(num_bumps >= 0 && num_bumps <= kMaxBumps, "num_bumps", num_bumps, "in [0, 4]");
      for (int i = 0; i < num_bumps; ++i) {
        const Bump& b = bumps[static_cast<size_t>(i)];
        Require(std::isfinite(b.centre_x_m) && std::isfinite(b.centre_y_m), "bumps[].centre", b.centre_x_m,
                "finite");
        Require(std::isfinite(b.amplitude_m) && std::abs(b.amplitude_m) <= 0.006 + 1e-12, "bumps[].amplitude_m",
                b.amplitude_m, "in [-0.006, 0.006] m");
        Require(std::isfinite(b.width_m) && b.width_m >= 0.015 - 1e-12 && b.width_m <= 0.5, "bumps[].width_m",
                b.width_m, "in [0.015, 0.5] m");
      }
      break;
  }
}

Surface::Surface() : Surface(SurfaceParameters{}) {}

Surface::Surface(const SurfaceParameters& p) : p_(p) {
  p_.Validate();
  plane_normal_W_ = Vec3(std::sin(p_.tilt_rad) * std::cos(p_.tilt_azimuth_rad),
                         std::sin(p_.tilt_rad) * std::sin(p_.tilt_azimuth_rad), std::cos(p_.tilt_rad));
  axis_W_ = Vec3(std::cos(p_.axis_azimuth_rad), std::sin(p_.axis_azimuth_rad), 0.0);
  lateral_W_ = Vec3::UnitZ().cross(axis_W_);
  axis_point_W_ = Vec3(p_.ref_x_m, p_.ref_y_m, p_.ref_z_m - p_.radius_m);
  for (int i = 0; i < p_.num_bumps; ++i) {
    const double a = p_.bumps[static_cast<size_t>(i)].amplitude_m;
    if (a > 0.0) max_height_m_ += a;
    if (a < 0.0) min_height_m_ += a;
  }
}

double Surface::HeightField(double x, double y, double* dh_dx, double* dh_dy, Curvature* second) const {
  double h = p_.ref_z_m, gx = 0.0, gy = 0.0;
  Curvature c;
  for (int i = 0; i < p_.num_bumps; ++i) {
    const Bump& b = p_.bumps[static_cast<size_t>(i)];
    const double dx = x - b.centre_x_m, dy = y - b.centre_y_m, w2 = b.width_m * b.width_m;
    const double g = b.amplitude_m * std::exp(-(dx * dx + dy * dy) / (2.0 * w2));
    h += g;
    gx -= g * dx / w2;
    gy -= g * dy / w2;
    c.hxx += g * (dx * dx / (w2 * w2) - 1.0 / w2);
    c.hxy += g * dx * dy / (w2 * w2);
    c.hyy += g * (dy * dy / (w2 * w2) - 1.0 / w2);
  }
  *dh_dx = gx;
  *dh_dy = gy;
  if (second != nullptr) *second = c;
  return h;
}

SurfacePoint Surface::Above(double x_m, double y_m) const {
  SurfacePoint s;
  if (!std::isfinite(x_m) || !std::isfinite(y_m)) return s;
  switch (p_.shape) {
    case Shape::kPlane: {
      const Vec3& n = plane_normal_W_;
      const double z = p_.ref_z_m - (n.x() * (x_m - p_.ref_x_m) + n.y() * (y_m - p_.ref_y_m)) / n.z();
      s.point_W = Vec3(x_m, y_m, z);
      s.normal_W = n;
      s.ok = true;
      break;
    }
    case Shape::kCylinder: {
      const double lat = (x_m - p_.ref_x_m) * lateral_W_.x() + (y_m - p_.ref_y_m) * lateral_W_.y();
      const double r = p_.radius_m;
      if (!(std::abs(lat) < r)) return s;
      const double up = std::sqrt(r * r - lat * lat);
      s.point_W = Vec3(x_m, y_m, axis_point_W_.z() + up);
      s.normal_W = (lat * lateral_W_ + up * Vec3::UnitZ()) / r;
      s.ok = true;
      break;
    }
    case Shape::kHeightField: {
      double hx = 0.0, hy = 0.0;
      const double z = HeightField(x_m, y_m, &hx, &hy);
      s.point_W = Vec3(x_m, y_m, z);
      s.normal_W = Vec3(-hx, -hy, 1.0).normalized();
      s.ok = true;
      break;
    }
  }
  return s;
}

Closest Surface::Nearest(const Vec3& p_W) const {
  Closest c;
  if (!p_W.allFinite()) return c;
  switch (p_.shape) {
    case Shape::kPlane: {
      const Vec3& n = plane_normal_W_;
      const double d = (p_W - Vec3(p_.ref_x_m, p_.ref_y_m, p_.ref_z_m)).dot(n);
      c.point_W = p_W - d * n;
      c.normal_W = n;
      c.signed_distance_m = d;
      c.ok = true;
      break;
    }
    case Shape::kCylinder: {
      const Vec3 w = p_W - axis_point_W_;
      const Vec3 perp = w - w.dot(axis_W_) * axis_W_;
      const double r = perp.norm();
      if (!(r > 1e-12)) return c;
      c.normal_W = perp / r;
      c.point_W = p_W + (p_.radius_m - r) * c.normal_W;
      c.signed_distance_m = r - p_.radius_m;
      c.ok = true;
      break;
    }
    case Shape::kHeightField: {
      // Newton on (u, v) for min 1/2 |(u, v, h(u, v)) - p|^2, from the point above p.
      double u = p_W.x(), v = p_W.y();
      for (int iter = 0; iter < 20; ++iter) {
        double hx = 0.0, hy = 0.0;
        Curvature k;
        const double h = HeightField(u, v, &hx, &hy, &k);
        const double hxx = k.hxx, hxy = k.hxy, hyy = k.hyy;
        const double rz = h - p_W.z();
        const double gu = (u - p_W.x()) + hx * rz, gv = (v - p_W.y()) + hy * rz;
        double a = 1.0 + hx * hx + rz * hxx, bb = hx * hy + rz * hxy, d = 1.0 + hy * hy + rz * hyy;
        double det = a * d - bb * bb;
        if (!(a > 0.0 && det > 1e-12)) {  // not convex here: the Gauss-Newton step instead
          a = 1.0 + hx * hx;
          bb = hx * hy;
          d = 1.0 + hy * hy;
          det = a * d - bb * bb;
        }
        const double du = -(d * gu - bb * gv) / det, dv = -(a * gv - bb * gu) / det;
        u += du;
        v += dv;
        if (std::abs(du) + std::abs(dv) < 1e-13) break;
      }
      const SurfacePoint s = Above(u, v);
      if (!s.ok) return c;
      c.point_W = s.point_W;
      c.normal_W = s.normal_W;
      c.signed_distance_m = (p_W - s.point_W).dot(s.normal_W);
      c.ok = true;
      break;
    }
  }
  return c;
}

bool Surface::Raycast(const Vec3& o, const Vec3& dir, double t_min, double t_max, double* t, Vec3* normal_W) const {
  if (!o.allFinite() || !dir.allFinite() || !(t_max > t_min)) return false;
  switch (p_.shape) {
    case Shape::kPlane: {
      const Vec3& n = plane_normal_W_;
      const double nd = n.dot(dir);
      if (!(nd < 0.0)) return false;  // parallel, or seen from inside
      const double hit = (Vec3(p_.ref_x_m, p_.ref_y_m, p_.ref_z_m) - o).dot(n) / nd;
      if (!(hit > t_min && hit < t_max)) return false;
      *t = hit;
      *normal_W = n;
      return true;
    }
    case Shape::kCylinder: {
      const Vec3 w = o - axis_point_W_;
      const Vec3 wp = w - w.dot(axis_W_) * axis_W_, dp = dir - dir.dot(axis_W_) * axis_W_;
      const double a = dp.squaredNorm(), b = wp.dot(dp), c = wp.squaredNorm() - p_.radius_m * p_.radius_m;
      const double disc = b * b - a * c;
      if (!(a > 0.0) || !(disc >= 0.0)) return false;
      const double hit = (-b - std::sqrt(disc)) / a;  // entering
      if (!(hit > t_min && hit < t_max)) return false;
      const Vec3 n = (wp + hit * dp) / p_.radius_m;
      if (!(n.z() > 0.0)) return false;  // the lower half is not skin
      *t = hit;
      *normal_W = n;
      return true;
    }
    case Shape::kHeightField: {
      // March through the slab that holds the surface in steps of at most 0.5 mm, then bisect the sign change
      // of g(t) = z(t) - h(x(t), y(t)) (> 0 above the surface).
      const double z_hi = p_.ref_z_m + max_height_m_ + 1e-6, z_lo = p_.ref_z_m + min_height_m_ - 1e-6;
      double ta = t_min, tb = t_max;
      if (std::abs(dir.z()) > 1e-15) {
        const double t_hi = (z_hi - o.z()) / dir.z(), t_lo = (z_lo - o.z()) / dir.z();
        ta = std::max(ta, std::min(t_hi, t_lo));
        tb = std::min(tb, std::max(t_hi, t_lo));
      } else if (o.z() > z_hi || o.z() < z_lo) {
        return false;
      }
      if (!(tb > ta)) return false;
      auto g = [&](double s) {
        double hx = 0.0, hy = 0.0;
        const Vec3 q = o + s * dir;
        return q.z() - HeightField(q.x(), q.y(), &hx, &hy);
      };
      const double step = 0.0005 / dir.norm();
      double s0 = ta, g0 = g(s0);
      if (!(g0 > 0.0)) return false;  // starts inside (or NaN)
      const int n_steps = static_cast<int>(std::ceil((tb - ta) / step));
      for (int k = 1; k <= n_steps; ++k) {
        const double s1 = std::min(tb, ta + k * step), g1 = g(s1);
        if (g1 <= 0.0) {
          double lo = s0, hi = s1;
          for (int it = 0; it < 50; ++it) {
            const double mid = 0.5 * (lo + hi);
            (g(mid) > 0.0 ? lo : hi) = mid;
          }
          const Vec3 q = o + hi * dir;
          const SurfacePoint sp = Above(q.x(), q.y());
          *t = hi;
          *normal_W = sp.normal_W;
          return true;
        }
        s0 = s1;
      }
      return false;
    }
  }
  return false;
}

Vec3 Surface::TangentAlong(double x_m, double y_m, double dx, double dy) const {
  const double len = std::hypot(dx, dy);
  const Vec3 flat = len > 0.0 ? Vec3(dx / len, dy / len, 0.0) : Vec3::UnitX();
  const SurfacePoint s = Above(x_m, y_m);
  if (!s.ok) return flat;
  const Vec3& n = s.normal_W;
  // Along the horizontal direction, the surface rises by -(n_x dx + n_y dy) / n_z.
  return Vec3(flat.x(), flat.y(), -(n.x() * flat.x() + n.y() * flat.y()) / n.z()).normalized();
}

}  // namespace hfv::surface
