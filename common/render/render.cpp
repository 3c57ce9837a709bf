#include "render/render.hpp"

#include <opencv2/core/hal/intrin.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>

namespace hfv::render {

using frames::Vec3;

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr int kCapPoints = 16;  // points of the polygon circumscribing a cylinder's cap (bounding outline only)

[[noreturn]] void Fail(const std::string& field, double value, const std::string& expected) {
  std::ostringstream os;
  os << "RendererParams." << field << " = " << value << ", expected " << expected;
  throw std::invalid_argument(os.str());
}

std::uint64_t SplitMix64(std::uint64_t* state) {
  std::uint64_t z = (*state += 0x9e3779b97f4a7c15ULL);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

double Uniform01(std::uint64_t* state) {  // in (0, 1)
  return (static_cast<double>(SplitMix64(state) >> 11) + 0.5) * (1.0 / 9007199254740992.0);
}

// Variance of round(X) for X ~ N(0, s^2).
double RoundedGaussianVariance(double s) {
  const int k_max = static_cast<int>(std::ceil(10.0 * s)) + 2;
  double var = 0.0;
  for (int k = 1; k <= k_max; ++k) {
    const double p = 0.5 * (std::erfc((k - 0.5) / (s * M_SQRT2)) - std::erfc((k + 0.5) / (s * M_SQRT2)));
    var += 2.0 * k * k * p;
  }
  return var;
}

// s such that Var(round(N(0, s^2))) = target_var (bisection; the variance is increasing in s).
double SigmaForRoundedVariance(double target_var) {
  double lo = 1e-3;
  double hi = std::sqrt(target_var) + 1.0;
  for (int i = 0; i < 100; ++i) {
    const double mid = 0.5 * (lo + hi);
    if (RoundedGaussianVariance(mid) < target_var) {
      lo = mid;
    } else {
      hi = mid;
    }
  }
  return 0.5 * (lo + hi);
}

constexpr float kInfF = std::numeric_limits<float>::infinity();

}  // namespace

namespace detail {

struct CylinderGeom {
  bool ok = false;
  cv::Rect box;   // pixel box of the outline, clipped to the image
  int row0 = 0;   // outline spans: span_buffer_[span_offset + (y - row0)] for y in [row0, row0 + box.height)
  int span_offset = 0;
  // Single-precision ray-casting constants (camera frame, metres): unit axis, the component of end A normal to
  // the axis, A . axis, |a_perp|^2 - r^2, length, r^2, 1 / r.
  float ax[3] = {0, 0, 0};
  float ap[3] = {0, 0, 0};
  float a_ax = 0, c0 = 0, len = 0, r2 = 0, inv_r = 0;
};

}  // namespace detail

namespace {

using detail::CylinderGeom;

// Ray-casts the pixels of one image row against a capped cylinder: ray i is t * (u0 + i du, dy, 1), so t is the
// depth z. Writes the nearest hit depth t[i] (+inf if none) and the unit outward normal there. Branch-free single
// precision so that it vectorises (with -fno-math-errno for the square root).
void CylinderRow(const CylinderGeom& c, float u0, float du, float dy, int n, float* __restrict t,
                 float* __restrict nx, float* __restrict ny, float* __restrict nz) {
  const float ax0 = c.ax[0], ax1 = c.ax[1], ax2 = c.ax[2];
  const float ap0 = c.ap[0], ap1 = c.ap[1], ap2 = c.ap[2];
  const float k_ax = dy * ax1 + ax2;
  const float a_ax = c.a_ax, c0 = c.c0, len = c.len, r2 = c.r2, inv_r = c.inv_r;
  for (int i = 0; i < n; ++i) {
    const float u = u0 + static_cast<float>(i) * du;
    const float dax = u * ax0 + k_ax;  // ray direction . axis
    const float p0 = u - dax * ax0, p1 = dy - dax * ax1, p2 = 1.0f - dax * ax2;  // its part normal to the axis
    const float qa = p0 * p0 + p1 * p1 + p2 * p2;
    const float qb = p0 * ap0 + p1 * ap1 + p2 * ap2;  // side: qa t^2 - 2 qb t + c0 = 0
    const float disc = qb * qb - qa * c0;
    const float ts = (qb - std::sqrt(std::max(disc, 0.0f))) / qa;
    const float hs = ts * dax - a_ax;  // height of the hit along the axis
    const bool side = (disc >= 0.0f) & (ts > 0.0f) & (hs >= 0.0f) & (hs <= len);  // & : no branches
    float best = side ? ts : kInfF;
    float n0 = (ts * p0 - ap0) * inv_r, n1 = (ts * p1 - ap1) * inv_r, n2 = (ts * p2 - ap2) * inv_r;
    const float inv_dax = 1.0f / dax;
    const float t0 = a_ax * inv_dax;  // cap at end A, normal -axis
    const float w00 = t0 * p0 - ap0, w01 = t0 * p1 - ap1, w02 = t0 * p2 - ap2;
    const bool cap0 = (t0 > 0.0f) & (t0 < best) & (w00 * w00 + w01 * w01 + w02 * w02 <= r2);
    best = cap0 ? t0 : best;
    n0 = cap0 ? -ax0 : n0;
    n1 = cap0 ? -ax1 : n1;
    n2 = cap0 ? -ax2 : n2;
    const float t1 = (a_ax + len) * inv_dax;  // cap at end B, normal +axis
    const float w10 = t1 * p0 - ap0, w11 = t1 * p1 - ap1, w12 = t1 * p2 - ap2;
    const bool cap1 = (t1 > 0.0f) & (t1 < best) & (w10 * w10 + w11 * w11 + w12 * w12 <= r2);
    best = cap1 ? t1 : best;
    n0 = cap1 ? ax0 : n0;
    n1 = cap1 ? ax1 : n1;
    n2 = cap1 ? ax2 : n2;
    t[i] = best;
    nx[i] = n0;
    ny[i] = n1;
    nz[i] = n2;
  }
}

// 2-D convex hull (Andrew's monotone chain) of n <= 2 kCapPoints points; returns the vertex count.
struct Pt {
  double x, y;
};
double Cross(const Pt& o, const Pt& a, const Pt& b) { return (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x); }
int ConvexHull(Pt* pts, int n, Pt* hull) {
  std::sort(pts, pts + n, [](const Pt& a, const Pt& b) { return a.x < b.x || (a.x == b.x && a.y < b.y); });
  int k = 0;
  for (int i = 0; i < n; ++i) {
    while (k >= 2 && Cross(hull[k - 2], hull[k - 1], pts[i]) <= 0.0) --k;
    hull[k++] = pts[i];
  }
  for (int i = n - 2, lower = k + 1; i >= 0; --i) {
    while (k >= lower && Cross(hull[k - 2], hull[k - 1], pts[i]) <= 0.0) --k;
    hull[k++] = pts[i];
  }
  return k > 1 ? k - 1 : k;
}

// Separable Gaussian with a symmetric kernel of 2 R + 1 taps (k[R] the centre), R a compile-time constant so that
// the tap loop unrolls and the pixel loop vectorises. Both passes are used for the background and for each
// region, with the same operations in the same order, so that a region blends exactly into the background.
template <int R>
void BlurRowT(const float* __restrict in, int stride, const float* __restrict k, int n, float* __restrict out) {
  for (int i = 0; i < n; ++i) {
    float acc = k[R] * in[i + stride * R];
    for (int j = 1; j <= R; ++j) acc += k[R + j] * (in[i + stride * (R - j)] + in[i + stride * (R + j)]);
    out[i] = acc;
  }
}

template <int R>
void BlurColumnT(const float* const* rows, const float* __restrict k, int n, std::uint8_t* __restrict out) {
  const float* __restrict centre = rows[R];
  for (int i = 0; i < n; ++i) {
    float acc = k[R] * centre[i];
    for (int j = 1; j <= R; ++j) acc += k[R + j] * (rows[R - j][i] + rows[R + j][i]);
    out[i] = static_cast<std::uint8_t>(std::min(255.0f, acc + 0.5f));
  }
}

constexpr int kMaxBlurRadius = 8;  // ceil(2.5 * 3 px)

void BlurRow(int r, const float* in, int stride, const float* k, int n, float* out) {
  switch (r) {
    case 1: return BlurRowT<1>(in, stride, k, n, out);
    case 2: return BlurRowT<2>(in, stride, k, n, out);
    case 3: return BlurRowT<3>(in, stride, k, n, out);
    case 4: return BlurRowT<4>(in, stride, k, n, out);
    case 5: return BlurRowT<5>(in, stride, k, n, out);
    case 6: return BlurRowT<6>(in, stride, k, n, out);
    case 7: return BlurRowT<7>(in, stride, k, n, out);
    default: return BlurRowT<8>(in, stride, k, n, out);
  }
}

void BlurColumn(int r, const float* const* rows, const float* k, int n, std::uint8_t* out) {
  switch (r) {
    case 1: return BlurColumnT<1>(rows, k, n, out);
    case 2: return BlurColumnT<2>(rows, k, n, out);
    case 3: return BlurColumnT<3>(rows, k, n, out);
    case 4: return BlurColumnT<4>(rows, k, n, out);
    case 5: return BlurColumnT<5>(rows, k, n, out);
    case 6: return BlurColumnT<6>(rows, k, n, out);
    case 7: return BlurColumnT<7>(rows, k, n, out);
    default: return BlurColumnT<8>(rows, k, n, out);
  }
}

}  // namespace

bool operator==(const SkinPlane& a, const SkinPlane& b) {
  return a.enabled == b.enabled && a.centre_C_m == b.centre_C_m && a.normal_C == b.normal_C &&
         a.axis_u_C == b.axis_u_C && a.half_size_u_m == b.half_size_u_m && a.half_size_v_m == b.half_size_v_m &&
         a.colour == b.colour && a.shape == b.shape;
}

void ValidateRendererParams(const RendererParams& p) {
  camera::ValidateIntrinsics(p.intrinsics);
  const Lighting& l = p.lighting;
  if (!l.light_C_m.allFinite()) Fail("lighting.light_C_m", l.light_C_m.norm(), "finite");
  if (!(l.ambient >= 0.0 && l.ambient <= 1.0)) Fail("lighting.ambient", l.ambient, "in [0, 1]");
  if (!(l.diffuse >= 0.0 && l.diffuse <= 1.0)) Fail("lighting.diffuse", l.diffuse, "in [0, 1]");
  if (!(l.ambient + l.diffuse <= 1.0 + 1e-12)) {
    Fail("lighting.ambient + lighting.diffuse", l.ambient + l.diffuse, "<= 1 (no colour saturates)");
  }
  const ImageNoise& n = p.noise;
  if (!(n.noise_sigma_grey == 0.0 || (n.noise_sigma_grey >= 0.5 && n.noise_sigma_grey <= 20.0))) {
    Fail("noise.noise_sigma_grey", n.noise_sigma_grey, "0 (off) or in [0.5, 20] grey levels");
  }
  if (!(n.blur_sigma_px == 0.0 || (n.blur_sigma_px >= 0.2 && n.blur_sigma_px <= 3.0))) {
    Fail("noise.blur_sigma_px", n.blur_sigma_px, "0 (off) or in [0.2, 3] px");
  }
}

Renderer::Renderer(const RendererParams& params) : Renderer(params, nullptr) {}

Renderer::Renderer(const RendererParams& params, const Renderer& share_noise_of)
    : Renderer(params, share_noise_of.noise_) {}

Renderer::Renderer(const RendererParams& params, std::shared_ptr<const NoiseTables> shared_noise)
    : params_((ValidateRendererParams(params), params)), camera_(params.intrinsics) {
  width_ = params_.intrinsics.width_px;
  height_ = params_.intrinsics.height_px;
  background_.create(height_, width_, CV_8UC3);
  background_blur_.create(height_, width_, CV_8UC3);
  work_.create(height_, width_, CV_8UC3);
  span_buffer_.assign(static_cast<std::size_t>(regions_.size()) * height_, Span{0, -1});
  out_spans_.assign(height_, Span{0, -1});
  h_spans_.assign(height_, Span{0, -1});
  row_buffer_.assign(static_cast<std::size_t>(width_) * 11, 0.0f);
  skin_depth_.assign(static_cast<std::size_t>(width_) * static_cast<std::size_t>(height_),
                     std::numeric_limits<float>::infinity());

  if (params_.noise.blur_sigma_px > 0.0) {
    const double s = params_.noise.blur_sigma_px;
    blur_radius_ = static_cast<int>(std::ceil(2.5 * s));  // the taps beyond 2.5 sigma weigh < 0.3 %
    kernel_.resize(2 * blur_radius_ + 1);
    double sum = 0.0;
    for (int j = -blur_radius_; j <= blur_radius_; ++j) sum += std::exp(-0.5 * j * j / (s * s));
    for (int j = -blur_radius_; j <= blur_radius_; ++j) {
      kernel_[j + blur_radius_] = static_cast<float>(std::exp(-0.5 * j * j / (s * s)) / sum);
    }
    hblur_.create(height_, width_, CV_32FC3);
    row_scratch_.resize(static_cast<std::size_t>(width_ + 2 * blur_radius_) * 3);
  }

  const std::size_t frame_bytes = static_cast<std::size_t>(width_) * height_ * 3;
  if (params_.noise.noise_sigma_grey > 0.0 && shared_noise != nullptr &&
      shared_noise->seed == params_.noise.seed && shared_noise->sigma == params_.noise.noise_sigma_grey &&
      shared_noise->a.size() == 2 * frame_bytes) {
    noise_ = std::move(shared_noise);
  } else if (params_.noise.noise_sigma_grey > 0.0) {
    // Two tables whose sum has the requested variance after rounding each table to integers.
    auto tables = std::make_shared<NoiseTables>();
    tables->seed = params_.noise.seed;
    tables->sigma = params_.noise.noise_sigma_grey;
    const double sigma = params_.noise.noise_sigma_grey;
    const double s_table = SigmaForRoundedVariance(0.5 * sigma * sigma);
    std::uint64_t state = params_.noise.seed ^ 0x6a09e667f3bcc908ULL;
    for (std::vector<std::int8_t>* table : {&tables->a, &tables->b}) {
      table->resize(2 * frame_bytes);
      for (std::size_t i = 0; i < table->size(); i += 2) {
        const double r = std::sqrt(-2.0 * std::log(Uniform01(&state)));
        const double phi = 2.0 * M_PI * Uniform01(&state);
        const double z[2] = {r * std::cos(phi), r * std::sin(phi)};
        for (int k = 0; k < 2 && i + k < table->size(); ++k) {
          const double v = std::round(s_table * z[k]);
          (*table)[i + k] = static_cast<std::int8_t>(std::max(-63.0, std::min(63.0, v)));
        }
      }
    }
    noise_ = std::move(tables);
  }
}

bool Renderer::PrepareSkin(const SkinPlane& skin) {
  skin_active_ = false;
  if (!skin.enabled) return true;
  if (!skin.centre_C_m.allFinite() || !skin.normal_C.allFinite() || !skin.axis_u_C.allFinite() ||
      !std::isfinite(skin.half_size_u_m) || !std::isfinite(skin.half_size_v_m) || skin.half_size_u_m <= 0.0 ||
      skin.half_size_v_m <= 0.0) {
    return false;
  }
  const double n_norm = skin.normal_C.norm();
  if (n_norm < 1e-12) return false;
  const Vec3 n = skin.normal_C / n_norm;
  Vec3 u = skin.axis_u_C - skin.axis_u_C.dot(n) * n;
  const double u_norm = u.norm();
  if (u_norm < 1e-9 * std::max(1.0, skin.axis_u_C.norm())) return false;
  u /= u_norm;
  skin_point_ = skin.centre_C_m;
  skin_normal_ = n;
  skin_u_ = u;
  skin_v_ = n.cross(u);
  skin_active_ = true;
  return true;
}

void Renderer::ComputeBackground(const SkinPlane& skin, bool skin_valid) {
  const camera::Intrinsics& k = params_.intrinsics;
  const Rgb8 bg = params_.background;
  const bool draw_skin = skin_valid && skin_active_;
  // Single precision, branch-free per row (vectorised): depth t = n.p0 / (n.d), in-plane coordinates
  // t (d.u) - p0.u and t (d.v) - p0.v, Lambert shade with the normal facing the camera.
  const float sn[3] = {float(skin_normal_.x()), float(skin_normal_.y()), float(skin_normal_.z())};
  const float su[3] = {float(skin_u_.x()), float(skin_u_.y()), float(skin_u_.z())};
  const float sv[3] = {float(skin_v_.x()), float(skin_v_.y()), float(skin_v_.z())};
  const float s_np = float(skin_normal_.dot(skin_point_));
  const float s_pu = float(skin_u_.dot(skin_point_)), s_pv = float(skin_v_.dot(skin_point_));
  const float hu = draw_skin ? float(skin.half_size_u_m) : -1.0f, hv = draw_skin ? float(skin.half_size_v_m) : -1.0f;
  const float lx = float(params_.lighting.light_C_m.x()), ly = float(params_.lighting.light_C_m.y()),
              lz = float(params_.lighting.light_C_m.z());
  const float amb = float(params_.lighting.ambient), dif = float(params_.lighting.diffuse);
  const float colour[3] = {float(skin.colour.r), float(skin.colour.g), float(skin.colour.b)};
  const float du = float(1.0 / k.fx_px);
  const float u0 = float(-k.cx_px / k.fx_px);
  float* __restrict shade_row = row_buffer_.data();
  const float kInf = std::numeric_limits<float>::infinity();
  const SkinShape* shape = draw_skin ? skin.shape : nullptr;
  for (int y = 0; y < height_; ++y) {
    float* __restrict depth_row = skin_depth_.data() + static_cast<std::size_t>(y) * static_cast<std::size_t>(width_);
    const float dy = float((y - k.cy_px) / k.fy_px);
    const float sn_row = sn[1] * dy + sn[2], su_row = su[1] * dy + su[2], sv_row = sv[1] * dy + sv[2];
    for (int x = 0; x < width_; ++x) {
      const float u = u0 + static_cast<float>(x) * du;
      const float nd = sn[0] * u + sn_row;
      const float t = s_np / nd;
      const float lu = t * (su[0] * u + su_row) - s_pu, lv = t * (sv[0] * u + sv_row) - s_pv;
      const bool hit = (t > 0.0f) & (std::abs(lu) <= hu) & (std::abs(lv) <= hv);
      const float l0 = lx - t * u, l1 = ly - t * dy, l2 = lz - t;
      const float facing = nd < 0.0f ? 1.0f : -1.0f;
      const float ndotl =
          facing * (sn[0] * l0 + sn[1] * l1 + sn[2] * l2) / std::sqrt(l0 * l0 + l1 * l1 + l2 * l2);
      shade_row[x] = hit ? amb + dif * std::max(ndotl, 0.0f) : -1.0f;
      depth_row[x] = hit ? t : kInf;
    }
    if (shape != nullptr) {  // a curved skin: its own ray caster, in double precision
      for (int x = 0; x < width_; ++x) {
        const double ud = (x - k.cx_px) / k.fx_px, vd = (y - k.cy_px) / k.fy_px;
        double t = 0.0;
        Vec3 n;
        if (!shape->Hit(Vec3(ud, vd, 1.0), &t, &n) || !(t > 0.0)) {
          shade_row[x] = -1.0f;
          depth_row[x] = kInf;
          continue;
        }
        const Vec3 l = params_.lighting.light_C_m - t * Vec3(ud, vd, 1.0);
        const double ndotl = n.dot(l) / l.norm();
        shade_row[x] = float(amb + dif * std::max(ndotl, 0.0));
        depth_row[x] = float(t);
      }
    }
    std::uint8_t* px = background_.ptr<std::uint8_t>(y);
    for (int x = 0; x < width_; ++x, px += 3) {
      const float shade = shade_row[x];
      if (shade < 0.0f) {
        px[0] = bg.r;
        px[1] = bg.g;
        px[2] = bg.b;
      } else {
        for (int c = 0; c < 3; ++c) px[c] = static_cast<std::uint8_t>(std::min(255.0f, colour[c] * shade + 0.5f));
      }
    }
  }
  if (blur_radius_ > 0) {
    Region all;
    all.row0 = 0;
    all.row1 = height_ - 1;
    all.offset = static_cast<int>(regions_.size() - 1) * height_;
    for (int y = 0; y < height_; ++y) span_buffer_[all.offset + y] = Span{0, width_ - 1};
    // Blur background_ into background_blur_ (BlurRegion reads work_, so point it at the background first).
    background_.copyTo(work_);
    BlurRegion(all, nullptr, 0, height_ - 1, &background_blur_);
  } else {
    background_.copyTo(background_blur_);
  }
  background_.copyTo(work_);
}

void Renderer::BlurRegion(const Region& region, const FrameNoise* noise, int out_row0, int out_row1, cv::Mat* out) {
  const int R = blur_radius_;
  const int r_out0 = std::max(out_row0, region.row0 - R);
  const int r_out1 = std::min(out_row1, region.row1 + R);
  if (r_out1 < r_out0) return;
  const int r_h0 = std::max(0, r_out0 - R);
  const int r_h1 = std::min(height_ - 1, r_out1 + R);
  const Span* drawn = &span_buffer_[region.offset];
  // Output spans: drawn spans within R rows, widened by R.
  for (int y = r_out0; y <= r_out1; ++y) {
    Span s{width_, -1};
    for (int yy = std::max(region.row0, y - R); yy <= std::min(region.row1, y + R); ++yy) {
      const Span& d = drawn[yy - region.row0];
      if (d.x1 < d.x0) continue;
      s.x0 = std::min(s.x0, d.x0 - R);
      s.x1 = std::max(s.x1, d.x1 + R);
    }
    s.x0 = std::max(s.x0, 0);
    s.x1 = std::min(s.x1, width_ - 1);
    out_spans_[y] = s;
  }
  // Horizontal-pass spans: output spans within R rows (covers the rows clamped at the image border).
  for (int y = r_h0; y <= r_h1; ++y) {
    Span s{width_, -1};
    for (int yy = std::max(r_out0, y - R); yy <= std::min(r_out1, y + R); ++yy) {
      const Span& o = out_spans_[yy];
      if (o.x1 < o.x0) continue;
      s.x0 = std::min(s.x0, o.x0);
      s.x1 = std::max(s.x1, o.x1);
    }
    h_spans_[y] = s;
  }
  const float* kernel = kernel_.data();
  for (int y = r_h0; y <= r_h1; ++y) {
    const Span s = h_spans_[y];
    if (s.x1 < s.x0) continue;
    const std::uint8_t* src = work_.ptr<std::uint8_t>(y);
    float* __restrict row = row_scratch_.data();
    if (s.x0 - R >= 0 && s.x1 + R < width_) {
      const std::uint8_t* __restrict in = src + 3 * (s.x0 - R);
      const int m = 3 * (s.x1 - s.x0 + 1 + 2 * R);
      for (int i = 0; i < m; ++i) row[i] = in[i];
    } else {  // replicate the edge pixels
      for (int x = s.x0 - R, i = 0; x <= s.x1 + R; ++x, i += 3) {
        const int xs = x < 0 ? 0 : (x >= width_ ? width_ - 1 : x);
        row[i] = src[3 * xs];
        row[i + 1] = src[3 * xs + 1];
        row[i + 2] = src[3 * xs + 2];
      }
    }
    BlurRow(R, row, 3, kernel, 3 * (s.x1 - s.x0 + 1), hblur_.ptr<float>(y) + 3 * s.x0);
  }
  const float* rows[2 * kMaxBlurRadius + 1];
  for (int y = r_out0; y <= r_out1; ++y) {
    const Span s = out_spans_[y];
    if (s.x1 < s.x0) continue;
    for (int j = -R; j <= R; ++j) {
      const int yy = std::max(0, std::min(height_ - 1, y + j));
      rows[j + R] = hblur_.ptr<float>(yy) + 3 * s.x0;
    }
    BlurColumn(R, rows, kernel, 3 * (s.x1 - s.x0 + 1), out->ptr<std::uint8_t>(y) + 3 * s.x0);
    if (noise != nullptr) AddNoiseToSpan(*noise, y, s.x0, s.x1, out);
  }
}

void Renderer::RestoreRegion(const Region& region) {
  const Span* drawn = &span_buffer_[region.offset];
  for (int y = region.row0; y <= region.row1; ++y) {
    const Span& s = drawn[y - region.row0];
    if (s.x1 < s.x0) continue;
    std::copy(background_.ptr<std::uint8_t>(y) + 3 * s.x0, background_.ptr<std::uint8_t>(y) + 3 * (s.x1 + 1),
              work_.ptr<std::uint8_t>(y) + 3 * s.x0);
  }
}

namespace {
// dst[i] = src[i] + a[i] + b[i], saturated to 0..255, for n bytes (src may be dst).
void AddNoiseBytes(const std::uint8_t* src, std::uint8_t* dst, const std::int8_t* __restrict a,
                   const std::int8_t* __restrict b, std::size_t n) {
  std::size_t i = 0;
#if CV_SIMD128
  // Saturating u8 + s8: shift the pixel to s8 (x ^ 0x80 = x - 128), add with signed saturation, shift back.
  const cv::v_uint8x16 bias = cv::v_setall_u8(0x80);
  for (; i + 16 <= n; i += 16) {
    const cv::v_int8x16 noise = cv::v_load(a + i) + cv::v_load(b + i);
    const cv::v_int8x16 shifted = cv::v_reinterpret_as_s8(cv::v_load(src + i) ^ bias) + noise;
    cv::v_store(dst + i, cv::v_reinterpret_as_u8(shifted) ^ bias);
  }
#endif
  for (; i < n; ++i) {
    const int v = int(src[i]) + int(a[i]) + int(b[i]);
    dst[i] = static_cast<std::uint8_t>(v < 0 ? 0 : (v > 255 ? 255 : v));
  }
}
}  // namespace

Renderer::FrameNoise Renderer::NoiseOf(std::uint64_t frame_index) const {
  const std::size_t period = static_cast<std::size_t>(width_) * 3 * height_;
  std::uint64_t state = params_.noise.seed * 0x9e3779b97f4a7c15ULL + frame_index;
  SplitMix64(&state);
  FrameNoise f;
  f.a = noise_->a.data() + SplitMix64(&state) % period;
  f.b = noise_->b.data() + SplitMix64(&state) % period;
  return f;
}

void Renderer::AddNoiseToSpan(const FrameNoise& noise, int y, int x0, int x1, cv::Mat* out) const {
  const std::size_t o = static_cast<std::size_t>(y) * width_ * 3 + 3 * static_cast<std::size_t>(x0);
  std::uint8_t* p = out->ptr<std::uint8_t>(y) + 3 * x0;
  AddNoiseBytes(p, p, noise.a + o, noise.b + o, 3 * static_cast<std::size_t>(x1 - x0 + 1));
}

namespace detail {

// Everything a frame needs to know about the cylinders (stack-allocated per frame).
struct FrameCylinders {
  std::array<CylinderGeom, kMaxCylinders> geom;
  int count = 0;
};

// What the drawing stages of one frame share: the rows they draw, the ray of a pixel, the light (single
// precision) and the per-row buffers (row_buffer_, width floats each).
struct FrameRows {
  int draw0 = 0, draw1 = -1;  // the rows drawn for the band
  const camera::Intrinsics* intrinsics = nullptr;
  float du = 0;  // ray x step per pixel (the ray of pixel x, y is t (u0 + x du, dy, 1))
  float amb = 0, dif = 0, lx = 0, ly = 0, lz = 0;
  float *r_t = nullptr, *r_nx = nullptr, *r_ny = nullptr, *r_nz = nullptr;
  float *r_occ = nullptr, *r_tmp = nullptr, *r_scratch = nullptr;  // r_scratch: 3 rows
  float *r_shade = nullptr, *r_cov = nullptr;
  float U0(int x) const { return static_cast<float>((x - intrinsics->cx_px) / intrinsics->fx_px); }
  float Dy(int y) const { return static_cast<float>((y - intrinsics->cy_px) / intrinsics->fy_px); }
};

}  // namespace detail

namespace {

using detail::FrameCylinders;
using detail::FrameRows;

// Minimum over the cylinders in `which` of their depth along the rays of row y, pixels x0..x0+n-1, into t_min
// (+inf where none is hit). Only pixels inside a cylinder's outline span are ray-cast.
void OccluderDepthRow(const FrameCylinders& cyl, const int* which, int count, const std::vector<detail::Span>& spans,
                      int y, int x0, int n, float u0, float du, float dy, float* t_min, float* t_tmp, float* scratch) {
  for (int i = 0; i < n; ++i) t_min[i] = kInfF;
  for (int o = 0; o < count; ++o) {
    const CylinderGeom& g = cyl.geom[which[o]];
    if (y < g.row0 || y >= g.row0 + g.box.height) continue;
    const detail::Span s = spans[g.span_offset + (y - g.row0)];
    const int a = std::max(s.x0, x0), b = std::min(s.x1, x0 + n - 1);
    if (b < a) continue;
    const int m = b - a + 1;
    CylinderRow(g, u0 + static_cast<float>(a - x0) * du, du, dy, m, t_tmp, scratch, scratch + m, scratch + 2 * m);
    float* __restrict dst = t_min + (a - x0);
    for (int i = 0; i < m; ++i) dst[i] = std::min(dst[i], t_tmp[i]);
  }
}

// The single-precision ray-casting constants of cylinder `in` into *g; false (g untouched but for them) if the
// cylinder is not finite, has no positive radius or no length.
bool CylinderRayConstants(const Cylinder& in, CylinderGeom* g) {
  const Vec3 axis = in.end_b_C_m - in.end_a_C_m;
  if (!in.end_a_C_m.allFinite() || !in.end_b_C_m.allFinite() || !std::isfinite(in.radius_m) ||
      in.radius_m <= 0.0 || axis.norm() < 1e-9) {
    return false;
  }
  const Vec3 ax = axis.normalized();
  const double a_ax = in.end_a_C_m.dot(ax);
  const Vec3 a_perp = in.end_a_C_m - a_ax * ax;
  for (int c = 0; c < 3; ++c) {
    g->ax[c] = static_cast<float>(ax[c]);
    g->ap[c] = static_cast<float>(a_perp[c]);
  }
  g->a_ax = static_cast<float>(a_ax);
  g->c0 = static_cast<float>(a_perp.squaredNorm() - in.radius_m * in.radius_m);
  g->len = static_cast<float>(axis.norm());
  g->r2 = static_cast<float>(in.radius_m * in.radius_m);
  g->inv_r = static_cast<float>(1.0 / in.radius_m);
  return true;
}

// A sphere in single precision for SphereRow: its centre [m] and |c|^2 - r^2 in C, and the 2x2 matrix E of its
// ellipse (q = p^T E p = 1 on the outline, p in px from the ellipse centre).
struct SphereShape {
  float cx = 0, cy = 0, cz = 0, cc = 0;
  float f00 = 0, f01 = 0, f11 = 0;
};

// One row of a sphere's pixels x = 0..n-1 (ray t (u0 + x du, dy, 1), x - px0 and py [px] from the ellipse centre):
// coverage, zero where a cylinder (f.r_occ) is nearer, into f.r_cov, Lambert shade into f.r_shade.
void SphereRow(const SphereShape& sp, const FrameRows& f, float px0, float py, float u0, float dy, int n) {
  const float du = f.du, amb = f.amb, dif = f.dif, lx = f.lx, ly = f.ly, lz = f.lz;
  const float* const r_occ = f.r_occ;
  float *const r_shade = f.r_shade, *const r_cov = f.r_cov;
  const float cx = sp.cx, cy = sp.cy, cz = sp.cz, cc = sp.cc;
  const float f00 = sp.f00, f01 = sp.f01, f11 = sp.f11;
  for (int x = 0; x < n; ++x) {
    // Coverage: 0.5 + signed distance [px] to the ellipse q = 1, q = p^T E p; for a circle it is exact.
    const float px = px0 + static_cast<float>(x);
    const float ex = f00 * px + f01 * py, ey = f01 * px + f11 * py;
    const float q = px * ex + py * ey;
    const float s = std::sqrt(q);
    const float g = std::sqrt(ex * ex + ey * ey);
    const float dist = q > 1e-12f ? (1.0f - s) * s / g : 1.0f;
    float coverage = std::min(1.0f, std::max(0.0f, 0.5f + dist));
    // Ray t (u, dy, 1) against the sphere; on the rim (no real root) the tangent point.
    const float u = u0 + static_cast<float>(x) * du;
    const float dd = u * u + dy * dy + 1.0f;
    const float dc = u * cx + dy * cy + cz;
    const float disc = std::max(0.0f, dc * dc - dd * cc);
    const float t = (dc - std::sqrt(disc)) / dd;
    coverage = t < r_occ[x] ? coverage : 0.0f;  // hidden behind a cylinder
    const float h0 = t * u, h1 = t * dy, h2 = t;
    const float n0 = h0 - cx, n1 = h1 - cy, n2 = h2 - cz;
    const float l0 = lx - h0, l1 = ly - h1, l2 = lz - h2;
    const float ndotl = (n0 * l0 + n1 * l1 + n2 * l2) /
                        std::sqrt((n0 * n0 + n1 * n1 + n2 * n2) * (l0 * l0 + l1 * l1 + l2 * l2));
    r_shade[x] = amb + dif * std::max(ndotl, 0.0f);
    r_cov[x] = coverage;
  }
}

}  // namespace

bool Renderer::UpdateBackground(const Scene& scene, RenderStats* stats) {
  const bool skin_valid = PrepareSkin(scene.skin);
  stats->skin_invalid = !skin_valid;
  const bool same_skin = skin_valid ? (cached_skin_valid_ && scene.skin == cached_skin_) : !cached_skin_valid_;
  if (have_background_ && same_skin) return false;
  ComputeBackground(scene.skin, skin_valid);
  have_background_ = true;
  cached_skin_valid_ = skin_valid;
  cached_skin_ = scene.skin;
  return true;
}

bool Renderer::CylinderOutline(const Cylinder& in, int index, CylinderGeom* g) {
  const camera::Intrinsics& k = params_.intrinsics;
  const Vec3 ax = (in.end_b_C_m - in.end_a_C_m).normalized();
  // Outline: the hull of the projected circumscribed cap polygons of the part with z >= z_clip, which contains
  // every point of that part (perspective preserves convexity in front of the camera).
  const double r_out = in.radius_m / std::cos(M_PI / kCapPoints);
  const double z_clip = r_out + 1e-3;
  Vec3 p0 = in.end_a_C_m;
  Vec3 p1 = in.end_b_C_m;
  if (p0.z() < z_clip && p1.z() < z_clip) return false;
  if (p0.z() < z_clip) p0 = p1 + (p0 - p1) * ((p1.z() - z_clip) / (p1.z() - p0.z()));
  if (p1.z() < z_clip) p1 = p0 + (p1 - p0) * ((p0.z() - z_clip) / (p0.z() - p1.z()));
  const Vec3 e1 = ax.unitOrthogonal();
  const Vec3 e2 = ax.cross(e1);
  Pt pts[2 * kCapPoints];
  Pt hull[2 * kCapPoints + 1];
  for (int c = 0; c < 2; ++c) {
    const Vec3& centre = c == 0 ? p0 : p1;
    for (int j = 0; j < kCapPoints; ++j) {
      const double phi = 2.0 * M_PI * j / kCapPoints;
      const Vec3 q = centre + r_out * (std::cos(phi) * e1 + std::sin(phi) * e2);
      pts[c * kCapPoints + j] = Pt{k.fx_px * q.x() / q.z() + k.cx_px, k.fy_px * q.y() / q.z() + k.cy_px};
    }
  }
  const int nh = ConvexHull(pts, 2 * kCapPoints, hull);
  hull[nh] = hull[0];
  double ymin = kInf, ymax = -kInf;
  for (int j = 0; j < nh; ++j) {
    ymin = std::min(ymin, hull[j].y);
    ymax = std::max(ymax, hull[j].y);
  }
  const int row0 = std::max(0, static_cast<int>(std::ceil(ymin)));
  const int row1 = std::min(height_ - 1, static_cast<int>(std::floor(ymax)));
  g->row0 = row0;
  g->span_offset = index * height_;
  int bx0 = width_, bx1 = -1;
  for (int y = row0; y <= row1; ++y) {
    double xmin = kInf, xmax = -kInf;
    for (int j = 0; j < nh; ++j) {
      const Pt& a = hull[j];
      const Pt& b = hull[j + 1];
      if ((y - a.y) * (y - b.y) > 0.0) continue;
      if (a.y == b.y) {
        xmin = std::min(xmin, std::min(a.x, b.x));
        xmax = std::max(xmax, std::max(a.x, b.x));
        continue;
      }
      const double x = a.x + (y - a.y) * (b.x - a.x) / (b.y - a.y);
      xmin = std::min(xmin, x);
      xmax = std::max(xmax, x);
    }
    Span s{0, -1};
    if (xmin <= xmax) {
      s.x0 = std::max(0, static_cast<int>(std::ceil(xmin)));
      s.x1 = std::min(width_ - 1, static_cast<int>(std::floor(xmax)));
    }
    if (s.x1 < s.x0) s = Span{0, -1};
    span_buffer_[g->span_offset + (y - row0)] = s;
    if (s.x1 >= s.x0) {
      bx0 = std::min(bx0, s.x0);
      bx1 = std::max(bx1, s.x1);
    }
  }
  if (bx1 < bx0) return false;
  g->box = cv::Rect(bx0, row0, bx1 - bx0 + 1, row1 - row0 + 1);
  return true;
}

void Renderer::DrawCylinders(const Scene& scene, const FrameCylinders& cyl, const FrameRows& f, RenderStats* stats) {
  const float du = f.du, amb = f.amb, dif = f.dif, lx = f.lx, ly = f.ly, lz = f.lz;
  float *const r_t = f.r_t, *const r_nx = f.r_nx, *const r_ny = f.r_ny, *const r_nz = f.r_nz;
  float *const r_occ = f.r_occ, *const r_tmp = f.r_tmp, *const r_scratch = f.r_scratch, *const r_shade = f.r_shade;
  for (int i = 0; i < cyl.count; ++i) {
    const CylinderGeom& g = cyl.geom[i];
    if (!g.ok) continue;
    const int y_first = std::max(g.row0, f.draw0), y_last = std::min(g.row0 + g.box.height - 1, f.draw1);
    if (y_last < y_first) continue;  // none of the rows this band draws
    ++stats->cylinders_drawn;
    const Rgb8 c8 = scene.cylinders[i].colour;
    const float colour[3] = {float(c8.r), float(c8.g), float(c8.b)};
    int others[kMaxCylinders];
    int num_others = 0;
    for (int j = 0; j < cyl.count; ++j) {
      if (j != i && cyl.geom[j].ok && (cyl.geom[j].box & g.box).area() > 0) others[num_others++] = j;
    }
    for (int y = y_first; y <= y_last; ++y) {
      const Span s = span_buffer_[g.span_offset + (y - g.row0)];
      if (s.x1 < s.x0) continue;
      const int n = s.x1 - s.x0 + 1;
      const float u0 = f.U0(s.x0), dy = f.Dy(y);
      CylinderRow(g, u0, du, dy, n, r_t, r_nx, r_ny, r_nz);
      OccluderDepthRow(cyl, others, num_others, span_buffer_, y, s.x0, n, u0, du, dy, r_occ, r_tmp, r_scratch);
      // The skin's depth at these pixels (+inf where there is none), from the cached background.
      const float* skin_t = skin_depth_.data() + static_cast<std::size_t>(y) * static_cast<std::size_t>(width_) + s.x0;
      for (int x = 0; x < n; ++x) {
        const float u = u0 + static_cast<float>(x) * du;
        const float t = r_t[x];
        const bool visible = (t < kInfF) & (t < r_occ[x]) & !(skin_t[x] < t);
        const float l0 = lx - t * u, l1 = ly - t * dy, l2 = lz - t;
        const float ndotl = (r_nx[x] * l0 + r_ny[x] * l1 + r_nz[x] * l2) / std::sqrt(l0 * l0 + l1 * l1 + l2 * l2);
        const float shade = amb + dif * std::max(ndotl, 0.0f);
        r_shade[x] = visible ? shade : -1.0f;
      }
      std::uint8_t* px = work_.ptr<std::uint8_t>(y) + 3 * s.x0;
      for (int x = 0; x < n; ++x, px += 3) {
        const float shade = r_shade[x];
        if (shade < 0.0f) continue;
        for (int c = 0; c < 3; ++c) px[c] = static_cast<std::uint8_t>(std::min(255.0f, colour[c] * shade + 0.5f));
      }
    }
    Region reg;
    reg.row0 = y_first;
    reg.row1 = y_last;
    reg.offset = g.span_offset + (y_first - g.row0);
    regions_[num_regions_++] = reg;
  }
}

int Renderer::SortSpheres(const Scene& scene, RenderStats* stats) {
  const int num_spheres = std::max(0, std::min(scene.num_spheres, kMaxSpheres));
  int num_order = 0;
  for (int i = 0; i < num_spheres; ++i) {
    const Sphere& s = scene.spheres[i];
    if (!s.centre_C_m.allFinite() || !std::isfinite(s.radius_m) || s.radius_m <= 0.0) {
      ++stats->spheres_invalid;
      continue;
    }
    if (s.centre_C_m.z() <= s.radius_m) {
      ++stats->spheres_culled;
      continue;
    }
    distance_[i] = s.centre_C_m.norm();
    int j = num_order++;
    while (j > 0 && distance_[order_[j - 1]] < distance_[i]) {  // insertion sort, descending distance
      order_[j] = order_[j - 1];
      --j;
    }
    order_[j] = i;
  }
  return num_order;
}

void Renderer::DrawSphere(const Sphere& sph, int order_index, const FrameCylinders& cyl, const FrameRows& f,
                          RenderStats* stats) {
  camera::SphereImage img;
  if (camera::ProjectSphere(camera_, sph.centre_C_m, sph.radius_m, &img) != camera::SphereStatus::kOk) {
    ++stats->spheres_culled;
    return;
  }
  const double e00 = img.shape_px(0, 0), e01 = img.shape_px(0, 1), e11 = img.shape_px(1, 1);
  const double det = e00 * e11 - e01 * e01;
  if (!(det > 0.0)) {
    ++stats->spheres_culled;
    return;
  }
  const double half_w = std::sqrt(e11 / det);  // sqrt((E^-1)_00)
  const double half_h = std::sqrt(e00 / det);
  const double mx = img.centre_px.x(), my = img.centre_px.y();
  const int x0 = std::max(0, static_cast<int>(std::floor(mx - half_w - 1.0)));
  const int x1 = std::min(width_ - 1, static_cast<int>(std::ceil(mx + half_w + 1.0)));
  const int y0 = std::max(0, static_cast<int>(std::floor(my - half_h - 1.0)));
  const int y1 = std::min(height_ - 1, static_cast<int>(std::ceil(my + half_h + 1.0)));
  if (x1 < x0 || y1 < y0) {
    ++stats->spheres_culled;
    return;
  }
  const int y_first = std::max(y0, f.draw0), y_last = std::min(y1, f.draw1);  // the rows this band draws
  if (y_last < y_first) return;
  ++stats->spheres_drawn;
  const cv::Rect box(x0, y0, x1 - x0 + 1, y1 - y0 + 1);
  int occluders[kMaxCylinders];
  int num_occluders = 0;
  for (int j = 0; j < cyl.count; ++j) {
    if (cyl.geom[j].ok && (cyl.geom[j].box & box).area() > 0) occluders[num_occluders++] = j;
  }
  SphereShape sp;
  sp.cx = float(sph.centre_C_m.x()), sp.cy = float(sph.centre_C_m.y()), sp.cz = float(sph.centre_C_m.z());
  sp.cc = float(sph.centre_C_m.squaredNorm() - sph.radius_m * sph.radius_m);
  sp.f00 = float(e00), sp.f01 = float(e01), sp.f11 = float(e11);
  const float colour[3] = {float(sph.colour.r), float(sph.colour.g), float(sph.colour.b)};
  const int n = x1 - x0 + 1;
  const float px0 = static_cast<float>(x0 - mx);
  const float u0 = f.U0(x0);
  for (int y = y_first; y <= y_last; ++y) {
    const float py = static_cast<float>(y - my);
    const float dy = f.Dy(y);
    OccluderDepthRow(cyl, occluders, num_occluders, span_buffer_, y, x0, n, u0, f.du, dy, f.r_occ, f.r_tmp,
                     f.r_scratch);
    SphereRow(sp, f, px0, py, u0, dy, n);
    std::uint8_t* pix = work_.ptr<std::uint8_t>(y) + 3 * x0;
    for (int x = 0; x < n; ++x, pix += 3) {
      const float cov = f.r_cov[x];
      if (!(cov > 0.0f)) continue;
      const float shade = f.r_shade[x];
      for (int c = 0; c < 3; ++c) {
        const float v = pix[c] + cov * (colour[c] * shade - pix[c]);
        pix[c] = static_cast<std::uint8_t>(std::min(255.0f, std::max(0.0f, v) + 0.5f));
      }
    }
  }
  Region reg;
  reg.row0 = y_first;
  reg.row1 = y_last;
  reg.offset = (kMaxCylinders + order_index) * height_;
  for (int y = y_first; y <= y_last; ++y) span_buffer_[reg.offset + (y - y_first)] = Span{x0, x1};
  regions_[num_regions_++] = reg;
}

void Renderer::BlurAndNoise(std::uint64_t frame_index, int band0, int band1, cv::Mat* image_rgb8) {
  const bool noisy = params_.noise.noise_sigma_grey > 0.0;
  const FrameNoise noise = noisy ? NoiseOf(frame_index) : FrameNoise{};
  const cv::Mat& base = blur_radius_ > 0 ? background_blur_ : work_;
  const std::size_t row_bytes = static_cast<std::size_t>(width_) * 3;
  for (int y = band0; y <= band1; ++y) {
    if (noisy) {
      const std::size_t o = static_cast<std::size_t>(y) * row_bytes;
      AddNoiseBytes(base.ptr<std::uint8_t>(y), image_rgb8->ptr<std::uint8_t>(y), noise.a + o, noise.b + o, row_bytes);
    } else {
      std::memcpy(image_rgb8->ptr<std::uint8_t>(y), base.ptr<std::uint8_t>(y), row_bytes);
    }
  }
  if (blur_radius_ > 0) {
    for (int r = 0; r < num_regions_; ++r) {
      BlurRegion(regions_[r], noisy ? &noise : nullptr, band0, band1, image_rgb8);
    }
  }
  for (int r = 0; r < num_regions_; ++r) RestoreRegion(regions_[r]);
}

RenderStats Renderer::RenderRows(const Scene& scene, std::uint64_t frame_index, int row_begin, int row_end,
                                 cv::Mat* image_rgb8) {
  RenderStats stats;
  if (image_rgb8->rows != height_ || image_rgb8->cols != width_ || image_rgb8->type() != CV_8UC3) {
    image_rgb8->create(height_, width_, CV_8UC3);
  }
  // The band's output rows, and the rows drawn for it: the blur of an output row reads the rows within 2 R.
  const int band0 = std::max(0, row_begin), band1 = std::min(height_, row_end) - 1;
  FrameRows f;
  f.draw0 = std::max(0, band0 - 2 * blur_radius_);
  f.draw1 = std::min(height_ - 1, band1 + 2 * blur_radius_);
  f.intrinsics = &params_.intrinsics;
  const Lighting& light = params_.lighting;
  f.du = static_cast<float>(1.0 / f.intrinsics->fx_px);
  f.amb = static_cast<float>(light.ambient);
  f.dif = static_cast<float>(light.diffuse);
  f.lx = static_cast<float>(light.light_C_m.x());
  f.ly = static_cast<float>(light.light_C_m.y());
  f.lz = static_cast<float>(light.light_C_m.z());
  float* const buf = row_buffer_.data();
  const std::size_t w = static_cast<std::size_t>(width_);
  f.r_t = buf, f.r_nx = buf + w, f.r_ny = buf + 2 * w, f.r_nz = buf + 3 * w;
  f.r_occ = buf + 4 * w, f.r_tmp = buf + 5 * w, f.r_scratch = buf + 6 * w;  // 3 w
  f.r_shade = buf + 9 * w, f.r_cov = buf + 10 * w;

  // 1. Skin background (cached).
  stats.background_recomputed = UpdateBackground(scene, &stats);
  num_regions_ = 0;

  // 2. Cylinders: geometry and outline spans first (they occlude one another), then pixels.
  FrameCylinders cyl;
  cyl.count = std::max(0, std::min(scene.num_cylinders, kMaxCylinders));
  for (int i = 0; i < cyl.count; ++i) {
    CylinderGeom& g = cyl.geom[i];
    g.ok = false;
    if (!CylinderRayConstants(scene.cylinders[i], &g)) {
      ++stats.cylinders_invalid;
    } else if (!CylinderOutline(scene.cylinders[i], i, &g)) {
      ++stats.cylinders_culled;
    } else {
      g.ok = true;
    }
  }
  DrawCylinders(scene, cyl, f, &stats);

  // 3. Spheres, far to near.
  const int num_order = SortSpheres(scene, &stats);
  for (int oi = 0; oi < num_order; ++oi) DrawSphere(scene.spheres[order_[oi]], oi, cyl, f, &stats);

  // 4. Blur only around what was drawn (elsewhere the pre-blurred background is exact) and noise, in one pass
  //    over the frame: the (blurred) background with its noise, then each drawn region's blurred pixels with
  //    theirs. The noise of a pixel is the same whatever covers it, and a pixel that two regions blur is
  //    written, then noised, by each in turn, so it carries the noise once.
  BlurAndNoise(frame_index, band0, band1, image_rgb8);
  return stats;
}

ParallelRenderer::ParallelRenderer(const RendererParams& params)
    : top_(params), bottom_(params, top_), split_(params.intrinsics.height_px / 2) {
  worker_ = std::thread([this] { Work(); });
}

ParallelRenderer::~ParallelRenderer() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  cv_.notify_all();
  worker_.join();
}

RenderStats ParallelRenderer::Render(const Scene& scene, std::uint64_t frame_index, cv::Mat* image_rgb8) {
  const int h = bottom_.params().intrinsics.height_px, w = bottom_.params().intrinsics.width_px;
  if (image_rgb8->rows != h || image_rgb8->cols != w || image_rgb8->type() != CV_8UC3) {
    image_rgb8->create(h, w, CV_8UC3);
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    scene_ = &scene;
    frame_ = frame_index;
    image_ = image_rgb8;
    requested_ = std::chrono::steady_clock::now();
    job_ = true;
    done_ = false;
  }
  cv_.notify_all();
  const int split = split_;
  const auto t0 = std::chrono::steady_clock::now();
  const RenderStats bottom = bottom_.RenderRows(scene, frame_index, split, h, image_rgb8);
  const double bottom_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::unique_lock<std::mutex> lock(mutex_);
  cv_.wait(lock, [&] { return done_; });
  // Move the cut towards equal times for the next frame: the tool and the landmarks are not spread evenly
  // over the rows, and the worker starts a little later than the caller. Any cut gives the same bytes.
  const double total_s = top_s_ + bottom_s;
  if (total_s > 0.0) {
    const int step = static_cast<int>(std::lround(0.5 * h * (bottom_s - top_s_) / total_s));
    split_ = std::max(h / 8, std::min(h - h / 8, split + std::max(-h / 8, std::min(h / 8, step))));
  }
  RenderStats s = bottom;
  s.spheres_drawn = std::max(top_stats_.spheres_drawn, bottom.spheres_drawn);
  s.cylinders_drawn = std::max(top_stats_.cylinders_drawn, bottom.cylinders_drawn);
  s.background_recomputed = top_stats_.background_recomputed || bottom.background_recomputed;
  return s;
}

void ParallelRenderer::Work() {
  std::unique_lock<std::mutex> lock(mutex_);
  for (;;) {
    cv_.wait(lock, [&] { return job_ || stop_; });
    if (stop_) return;
    job_ = false;
    const Scene* scene = scene_;
    const std::uint64_t frame = frame_;
    cv::Mat* image = image_;
    const int split = split_;
    const auto requested = requested_;
    lock.unlock();
    // Timed from the request, so that the time it took this thread to wake counts on its side.
    const RenderStats top = top_.RenderRows(*scene, frame, 0, split, image);
    const double top_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - requested).count();
    lock.lock();
    top_stats_ = top;
    top_s_ = top_s;
    done_ = true;
    cv_.notify_all();
  }
}

}  // namespace hfv::render
