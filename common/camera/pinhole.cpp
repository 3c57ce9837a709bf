#include "camera/pinhole.hpp"

#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>

namespace hfv::camera {

Intrinsics DefaultIntrinsics() {
  Intrinsics k;
  k.width_px = 640;   // dVRK Classic endoscope image width (docs/METHOD.md §Facts)
  k.height_px = 480;  // and height
  k.fx_px = 800.0;    // f ~ 800 px (docs/METHOD.md §Facts): ~44 deg horizontal field of view
  k.fy_px = 800.0;    // square pixels
  k.cx_px = 319.5;    // principal point at the image centre: pixel centres run 0 .. width-1
  k.cy_px = 239.5;
  return k;
}

namespace {
[[noreturn]] void Fail(const std::string& field, double actual, const std::string& expected) {
  std::ostringstream os;
  os << "camera intrinsics: " << field << " = " << actual << ", expected " << expected;
  throw std::invalid_argument(os.str());
}
}  // namespace

void ValidateIntrinsics(const Intrinsics& k) {
  if (k.width_px <= 0) Fail("width_px", k.width_px, "> 0");
  if (k.height_px <= 0) Fail("height_px", k.height_px, "> 0");
  if (!std::isfinite(k.fx_px) || k.fx_px <= 0.0) Fail("fx_px", k.fx_px, "finite and > 0");
  if (!std::isfinite(k.fy_px) || k.fy_px <= 0.0) Fail("fy_px", k.fy_px, "finite and > 0");
  if (!std::isfinite(k.cx_px) || k.cx_px < 0.0 || k.cx_px > k.width_px)
    Fail("cx_px", k.cx_px, "inside [0, width_px = " + std::to_string(k.width_px) + "]");
  if (!std::isfinite(k.cy_px) || k.cy_px < 0.0 || k.cy_px > k.height_px)
    Fail("cy_px", k.cy_px, "inside [0, height_px = " + std::to_string(k.height_px) + "]");
}

PinholeCamera::PinholeCamera(const Intrinsics& k) : k_(k) { ValidateIntrinsics(k_); }

ProjectStatus PinholeCamera::ProjectCentred(const frames::Vec3& p_C, Vec2* uv_px) const {
  if (!p_C.allFinite()) return ProjectStatus::kNotFinite;
  if (p_C.z() <= kMinDepth_m) return ProjectStatus::kBehindCamera;
  (*uv_px)(0) = k_.fx_px * p_C.x() / p_C.z();
  (*uv_px)(1) = k_.fy_px * p_C.y() / p_C.z();
  return ProjectStatus::kOk;
}

ProjectStatus PinholeCamera::Project(const frames::Vec3& p_C, Vec2* uv_px) const {
  Vec2 c;
  const ProjectStatus st = ProjectCentred(p_C, &c);
  if (st != ProjectStatus::kOk) return st;
  *uv_px = c + Vec2(k_.cx_px, k_.cy_px);
  return ProjectStatus::kOk;
}

ProjectStatus PinholeCamera::ProjectFeatures(const frames::Vec3 p_C[kNumPoints], Features* s_px,
                                             Depths* Z_m) const {
  Features s;
  Depths Z;
  for (int i = 0; i < kNumPoints; ++i) {
    Vec2 uv;
    const ProjectStatus st = ProjectCentred(p_C[i], &uv);
    if (st != ProjectStatus::kOk) return st;
    s.segment<2>(2 * i) = uv;
    Z(i) = p_C[i].z();
  }
  *s_px = s;
  *Z_m = Z;
  return ProjectStatus::kOk;
}

bool PinholeCamera::InImage(const Vec2& uv_px) const {
  return uv_px.allFinite() && uv_px.x() >= -0.5 && uv_px.x() <= k_.width_px - 0.5 && uv_px.y() >= -0.5 &&
         uv_px.y() <= k_.height_px - 0.5;
}

InteractionStatus PinholeCamera::PointInteraction(const Vec2& uv_px, double Z_m, Mat26* L) const {
  if (!uv_px.allFinite()) return InteractionStatus::kNotFinite;
  if (!std::isfinite(Z_m) || Z_m <= kMinDepth_m) return InteractionStatus::kBadDepth;
  const double u = uv_px.x();
  const double v = uv_px.y();
  const double fx = k_.fx_px;
  const double fy = k_.fy_px;
  // diag(fx, fy) * [-1/Z, 0, x/Z, x y, -(1 + x^2), y ; 0, -1/Z, y/Z, 1 + y^2, -x y, -x], x = u/fx, y = v/fy.
  (*L) << -fx / Z_m, 0.0, u / Z_m, u * v / fy, -(fx * fx + u * u) / fx, fx * v / fy,  //
      0.0, -fy / Z_m, v / Z_m, (fy * fy + v * v) / fy, -u * v / fx, -fy * u / fx;
  return InteractionStatus::kOk;
}

InteractionStatus PinholeCamera::Interaction(const Features& s_px, const Depths& Z_m, Mat86* L) const {
  Mat86 out;
  for (int i = 0; i < kNumPoints; ++i) {
    Mat26 Li;
    const InteractionStatus st = PointInteraction(s_px.segment<2>(2 * i), Z_m(i), &Li);
    if (st != InteractionStatus::kOk) return st;
    out.middleRows<2>(2 * i) = Li;
  }
  *L = out;
  return InteractionStatus::kOk;
}

InteractionStatus PinholeCamera::Interaction(DepthChoice choice, const Features& s_px, const Depths& Z_m,
                                             const Features& s_star_px, const Depths& Z_star_m, Mat86* L) const {
  switch (choice) {
    case DepthChoice::kCurrent:
      return Interaction(s_px, Z_m, L);
    case DepthChoice::kDesired:
      return Interaction(s_star_px, Z_star_m, L);
    case DepthChoice::kMean: {
      Mat86 Lc;
      Mat86 Ld;
      InteractionStatus st = Interaction(s_px, Z_m, &Lc);
      if (st != InteractionStatus::kOk) return st;
      st = Interaction(s_star_px, Z_star_m, &Ld);
      if (st != InteractionStatus::kOk) return st;
      *L = 0.5 * (Lc + Ld);
      return InteractionStatus::kOk;
    }
  }
  return InteractionStatus::kNotFinite;
}

PinvStatus PseudoInverse(const Mat86& A, double damping, Mat68* A_pinv, double* sigma_min, double* sigma_max,
                         double rel_tol) {
  return PseudoInverseT<8, 6>(A, damping, A_pinv, sigma_min, sigma_max, rel_tol);
}

SphereStatus ProjectSphere(const PinholeCamera& camera, const frames::Vec3& p_C, double radius_m,
                           SphereImage* out) {
  if (!p_C.allFinite() || !std::isfinite(radius_m)) return SphereStatus::kNotFinite;
  const double r2 = radius_m * radius_m;
  const double cz = p_C.z();
  if (radius_m <= 0.0 || cz <= radius_m) return SphereStatus::kNotAnEllipse;
  const double cx = p_C.x();
  const double cy = p_C.y();
  // Silhouette cone: rays d with (d.c)^2 = |d|^2 (|c|^2 - r^2). On the normalised plane d = (x, y, 1) this is the
  // conic (x, y, 1) Q (x, y, 1)^T = 0 with Q = (|c|^2 - r^2) I - c c^T, negative inside.
  const double k = p_C.squaredNorm() - r2;
  const double a = cz * cz - r2;  // > 0
  const Vec2 centre_n(cx * cz / a, cy * cz / a);
  Mat2 M2;
  M2 << k - cx * cx, -cx * cy, -cx * cy, k - cy * cy;  // det = k a
  const double rhs = r2 * k / a;                        // (x - x0)^T M2 (x - x0) = rhs on the ellipse
  const double area_n = M_PI * r2 * std::sqrt(k) / (a * std::sqrt(a));
  const Intrinsics& in = camera.intrinsics();
  SphereImage img;
  img.centre_centred_px = Vec2(in.fx_px * centre_n.x(), in.fy_px * centre_n.y());
  img.centre_px = img.centre_centred_px + Vec2(in.cx_px, in.cy_px);
  img.area_px2 = area_n * in.fx_px * in.fy_px;
  const Eigen::DiagonalMatrix<double, 2> Dinv(1.0 / in.fx_px, 1.0 / in.fy_px);
  img.shape_px = Dinv * (M2 / rhs) * Dinv;
  if (!img.centre_px.allFinite() || !std::isfinite(img.area_px2)) return SphereStatus::kNotFinite;
  *out = img;
  return SphereStatus::kOk;
}

}  // namespace hfv::camera
