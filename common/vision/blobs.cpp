#include "vision/blobs.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>

namespace hfv::vision {

namespace {

constexpr float kLarge = 1e9f;

[[noreturn]] void Reject(const std::string& field, double value, const std::string& expected) {
  std::ostringstream s;
  s << "blob params: " << field << " = " << value << ", expected " << expected;
  throw std::invalid_argument(s.str());
}

// Scalar copy of the class response for validation (the same formula as BlobDetector::ResponseF).
double ResponseOf(const Rgb& c, double k, double r, double g, double b) {
  const double p[3] = {r, g, b};
  const double cc[3] = {double(c.r), double(c.g), double(c.b)};
  const double m = std::max({cc[0], cc[1], cc[2]});
  double s = 1e300, d = -1e300;
  for (int ch = 0; ch < 3; ++ch) {
    if (cc[ch] >= 0.5 * m) s = std::min(s, p[ch] / cc[ch]);
  }
  for (int ch = 0; ch < 3; ++ch) {
    if (cc[ch] < 0.5 * m) d = std::max(d, p[ch] - s * cc[ch]);
  }
  return m * s - k * d;
}

}  // namespace

double ClassOpponentGain(const BlobParams& p, int cls) {
  const Rgb& c = p.colours[cls];
  const double k_max = p.opponent_gain;
  // Only the skin classes: their spheres rest on the skin, so the skin is what their rims mix with. The
  // end-effector plate is seen over the shaft, the skin and the background alike and keeps opponent_gain (a lower
  // k let the shaft's rim pass into its weight: 2 whole blobs of vision_test's 500 random poses were rejected).
  if (!(p.skin_level > 0.0) || p.distractors.empty() || !IsSkinClass(static_cast<LandmarkClass>(cls + 1))) {
    return k_max;
  }
  // f_skin(k) = M s_skin - k d_skin: the largest k in [1, opponent_gain] with f_skin >= -skin_level M min_shade.
  const Rgb& d = p.distractors[0];
  const double m = std::max({c.r, c.g, c.b});
  const double f1 = ResponseOf(c, 1.0, d.r, d.g, d.b);
  const double f0 = ResponseOf(c, 0.0, d.r, d.g, d.b);
  const double d_skin = f0 - f1;  // the opponent term at k = 1
  if (!(d_skin > 0.0)) return k_max;
  const double k = (f0 + p.skin_level * m * p.min_shade) / d_skin;
  return std::clamp(k, 1.0, k_max);
}

const char* LandmarkClassName(LandmarkClass c) {
  switch (c) {
    case LandmarkClass::kEndEffector: return "end_effector";
    case LandmarkClass::kIdle: return "idle";
    case LandmarkClass::kTarget: return "target";
    case LandmarkClass::kDone: return "done";
    default: return "none";
  }
}

void ValidateBlobParams(const BlobParams& p) {
  if (!(p.min_shade > 0.0 && p.min_shade <= 1.0)) Reject("min_shade", p.min_shade, "in (0, 1]");
  if (!(p.opponent_gain >= 1.0 && p.opponent_gain <= 10.0)) Reject("opponent_gain", p.opponent_gain, "in [1, 10]");
  if (!(p.skin_level >= 0.0 && p.skin_level <= 10.0)) Reject("skin_level", p.skin_level, "in [0, 10]");
  if (!(p.high_level > 0.0 && p.high_level <= 1.0)) Reject("high_level", p.high_level, "in (0, 1]");
  if (!(p.low_level > 0.0 && p.low_level < p.high_level * p.min_shade)) {
    Reject("low_level", p.low_level, "in (0, high_level * min_shade)");
  }
  if (p.subsample < 1 || p.subsample > 4) Reject("subsample", p.subsample, "1..4");
  if (p.min_core_samples < 1) Reject("min_core_samples", p.min_core_samples, ">= 1");
  if (!(p.blur_sigma_px >= 0.0 && p.blur_sigma_px <= 3.0)) Reject("blur_sigma_px", p.blur_sigma_px, "in [0, 3]");
  if (!(p.min_area_px2 > 0.0 && p.max_area_px2 > p.min_area_px2)) {
    Reject("min_area_px2 / max_area_px2", p.min_area_px2, "0 < min_area_px2 < max_area_px2");
  }
  if (!(p.dead_zone >= 0.0 && p.dead_zone < 0.5)) Reject("dead_zone", p.dead_zone, "in [0, 0.5)");
  if (!(p.rival_margin >= 0.0)) Reject("rival_margin", p.rival_margin, ">= 0 grey levels^2");
  if (!(p.max_asymmetry > 0.0)) Reject("max_asymmetry", p.max_asymmetry, "> 0");
  if (!(p.max_shape_error_px > 0.0)) Reject("max_shape_error_px", p.max_shape_error_px, "> 0 px");
  if (p.max_blobs < 1 || p.max_blobs > 1024) Reject("max_blobs", p.max_blobs, "1..1024");
  if (p.distractors.empty() || p.distractors.size() > 4) {
    Reject("distractors.size()", double(p.distractors.size()), "1..4");
  }
  for (const Rgb& d : p.distractors) {
    if (d.r + d.g + d.b <= 0) Reject("distractors", 0, "non-black colours");
  }
  for (int i = 0; i < kNumClasses; ++i) {
    const Rgb& c = p.colours[i];
    const std::string name = std::string("colours.") + LandmarkClassName(static_cast<LandmarkClass>(i + 1));
    const int m = std::max({c.r, c.g, c.b});
    const int mn = std::min({c.r, c.g, c.b});
    if (m < 100 || m > 255 || mn < 0) Reject(name + " max channel", m, "in [100, 255] (a bright, saturated colour)");
    if (2 * mn >= m) Reject(name + " min channel", mn, "< half the max channel (a saturated colour)");
    const double t0 = p.low_level * m;
    auto check = [&](const Rgb& d, const std::string& what) {
      const double f = ResponseOf(c, ClassOpponentGain(p, i), d.r, d.g, d.b);
      if (f > 0.5 * t0) {
        Reject(name + " response to " + what + " (" + std::to_string(d.r) + "," + std::to_string(d.g) + "," +
                   std::to_string(d.b) + ")",
               f, "<= " + std::to_string(0.5 * t0) + ": the colours are too close to tell apart");
      }
    };
    for (const Rgb& d : p.distractors) check(d, "a distractor");
    for (int j = 0; j < kNumClasses; ++j) {
      if (j != i) check(p.colours[j], LandmarkClassName(static_cast<LandmarkClass>(j + 1)));
    }
  }
}

BlobDetector::BlobDetector(const BlobParams& params, const camera::Intrinsics& intrinsics)
    : params_(params), intrinsics_(intrinsics) {
  ValidateBlobParams(params_);
  camera::ValidateIntrinsics(intrinsics_);
  for (int i = 0; i < kNumClasses; ++i) {
    const Rgb& c = params_.colours[i];
    ClassModel& cm = classes_[i];
    const float cc[3] = {float(c.r), float(c.g), float(c.b)};
    cm.m = std::max({cc[0], cc[1], cc[2]});
    for (int ch = 0; ch < 3; ++ch) {
      cm.c[ch] = cc[ch];
      const bool hi = cc[ch] >= 0.5f * cm.m;
      cm.inv_hi[ch] = hi ? 1.0f / cc[ch] : 0.0f;
      cm.hi_pad[ch] = hi ? 0.0f : kLarge;
      cm.lo[ch] = hi ? 0.0f : 1.0f;
      cm.lo_pad[ch] = hi ? -kLarge : 0.0f;
    }
    cm.k = static_cast<float>(ClassOpponentGain(params_, i));
    cm.t0 = static_cast<float>(params_.low_level * cm.m);
    cm.t1 = static_cast<float>(params_.high_level * params_.min_shade * cm.m);
    cm.inv_span = 1.0f / (cm.t1 - cm.t0);
    // Rim mixtures with a distractor or with another landmark (a sphere overlapping a sphere of another class).
    std::vector<Rgb> partners = params_.distractors;
    for (int o = 0; o < kNumClasses; ++o) {
      if (o != i) partners.push_back(params_.colours[o]);
    }
    cm.num_mix = static_cast<int>(partners.size());
    // Rivals: another class's rim over a distractor. A pixel that such a pair explains better than any pair
    // with this class's colour gets weight 0 (the rim of a neighbouring sphere of another colour).
    cm.num_rivals = 0;
    for (int o = 0; o < kNumClasses; ++o) {
      if (o == i) continue;
      for (const Rgb& d : params_.distractors) {
        const Rgb& oc = params_.colours[o];
        Rival& rv = cm.rivals[cm.num_rivals++];
        const double a0[3] = {double(oc.r), double(oc.g), double(oc.b)};
        const double b0[3] = {double(d.r), double(d.g), double(d.b)};
        const double a = a0[0] * a0[0] + a0[1] * a0[1] + a0[2] * a0[2];
        const double b = a0[0] * b0[0] + a0[1] * b0[1] + a0[2] * b0[2];
        const double e = b0[0] * b0[0] + b0[1] * b0[1] + b0[2] * b0[2];
        const double det = a * e - b * b;
        for (int ch = 0; ch < 3; ++ch) {
          rv.c[ch] = float(a0[ch]);
          rv.mix.d[ch] = float(b0[ch]);
        }
        rv.mix.g00 = float(e / det);
        rv.mix.g01 = float(-b / det);
        rv.mix.g11 = float(a / det);
      }
    }
    for (int j = 0; j < cm.num_mix; ++j) {
      const Rgb& d = partners[j];
      const double dd[3] = {double(d.r), double(d.g), double(d.b)};
      const double a = cc[0] * cc[0] + cc[1] * cc[1] + cc[2] * cc[2];
      const double b = cc[0] * dd[0] + cc[1] * dd[1] + cc[2] * dd[2];
      const double e = dd[0] * dd[0] + dd[1] * dd[1] + dd[2] * dd[2];
      const double det = a * e - b * b;
      Mixture& mx = cm.mix[j];
      for (int ch = 0; ch < 3; ++ch) mx.d[ch] = float(dd[ch]);
      mx.g00 = float(e / det);
      mx.g01 = float(-b / det);
      mx.g11 = float(a / det);
    }
  }
  const int s = params_.subsample;
  grid_w_ = (intrinsics_.width_px + s - 1) / s;
  grid_h_ = (intrinsics_.height_px + s - 1) / s;
  labels_.assign(static_cast<size_t>(grid_w_) * grid_h_, 0);
  stack_.reserve(labels_.size());
  screen_r_.assign(static_cast<size_t>(grid_w_), 0.0f);
  screen_g_ = screen_b_ = screen_best_ = screen_label_ = screen_r_;
  margin_px_ = s + static_cast<int>(std::ceil(3.0 * params_.blur_sigma_px)) + 2;
}

inline float BlobDetector::ResponseF(const ClassModel& cm, float r, float g, float b) const {
  // std::min / std::max of the three written out on values (the same first extremum), so that Detect's screen
  // vectorises: the initializer-list forms kept it scalar.
  const float h0 = r * cm.inv_hi[0] + cm.hi_pad[0], h1 = g * cm.inv_hi[1] + cm.hi_pad[1],
              h2 = b * cm.inv_hi[2] + cm.hi_pad[2];
  const float h01 = h1 < h0 ? h1 : h0;
  const float s = h2 < h01 ? h2 : h01;
  const float l0 = (r - s * cm.c[0]) * cm.lo[0] + cm.lo_pad[0], l1 = (g - s * cm.c[1]) * cm.lo[1] + cm.lo_pad[1],
              l2 = (b - s * cm.c[2]) * cm.lo[2] + cm.lo_pad[2];
  const float l01 = l0 < l1 ? l1 : l0;
  const float d = l01 < l2 ? l2 : l01;
  return cm.m * s - cm.k * d;
}

double BlobDetector::Response(LandmarkClass cls, int r, int g, int b) const {
  const int i = static_cast<int>(cls) - 1;
  if (i < 0 || i >= kNumClasses) return 0.0;
  return ResponseF(classes_[i], float(r), float(g), float(b));
}

float BlobDetector::CoverageWeight(int cls, float r, float g, float b) const {
  if (params_.weight_rule == WeightRule::kResponse) {
    const ClassModel& rc = classes_[cls];
    return std::clamp((ResponseF(rc, r, g, b) - rc.t0) * rc.inv_span, 0.0f, 1.0f);
  }
  for (int o = 0; o < kNumClasses; ++o) {
    if (o != cls && ResponseF(classes_[o], r, g, b) > classes_[o].t0) return 0.0f;
  }
  const ClassModel& cm = classes_[cls];
  const float cp = cm.c[0] * r + cm.c[1] * g + cm.c[2] * b;
  const float pp = r * r + g * g + b * b;
  float best_res = 3.4e38f, best_x = 0.0f;
  for (int j = 0; j < cm.num_mix; ++j) {
    const Mixture& mx = cm.mix[j];
    const float dp = mx.d[0] * r + mx.d[1] * g + mx.d[2] * b;
    const float x = mx.g00 * cp + mx.g01 * dp;
    const float y = mx.g01 * cp + mx.g11 * dp;
    const float res = pp - x * cp - y * dp;
    if (res < best_res) {
      best_res = res;
      best_x = x;
    }
  }
  // Dead zone: 8-bit rounding of a slowly shaded background leaves spatially coherent offsets of about +-0.01
  // and the noise about 0.03 (1 sigma), which would pull the centroid towards the window's centre; below
  // dead_zone the weight is 0, above it linear in the coverage. Negative values (noise, or a pair fitted with
  // the wrong distractor) are 0: with several near-parallel distractors the fit's x is not zero-mean there.
  const float a = best_x / static_cast<float>(params_.min_shade);
  const float dz = static_cast<float>(params_.dead_zone);
  if (a < dz) return 0.0f;
  for (int j = 0; j < cm.num_rivals; ++j) {
    const Rival& rv = cm.rivals[j];
    const float op = rv.c[0] * r + rv.c[1] * g + rv.c[2] * b;
    const float dp = rv.mix.d[0] * r + rv.mix.d[1] * g + rv.mix.d[2] * b;
    const float x = rv.mix.g00 * op + rv.mix.g01 * dp;
    const float y = rv.mix.g01 * op + rv.mix.g11 * dp;
    if (x > 0.0f && pp - x * op - y * dp + static_cast<float>(params_.rival_margin) < best_res) return 0.0f;
  }
  const float w = (a - dz) / (1.0f - dz);  // still linear in the coverage, 1 at full cover
  return std::min(w, 1.0f);
}

double BlobDetector::Weight(LandmarkClass cls, int r, int g, int b) const {
  const int i = static_cast<int>(cls) - 1;
  if (i < 0 || i >= kNumClasses) return 0.0;
  return CoverageWeight(i, float(r), float(g), float(b));
}

DetectStats BlobDetector::Detect(const cv::Mat& rgb, std::vector<Blob>* blobs) {
  DetectStats stats;
  blobs->clear();
  if (rgb.type() != CV_8UC3 || rgb.cols != intrinsics_.width_px || rgb.rows != intrinsics_.height_px) {
    stats.bad_image = true;
    return stats;
  }
  const int s = params_.subsample;
  // 1. Screen: label every grid sample whose best class response is above that class's t1. Per row, the
  // samples' channels go into float rows, then each class runs over the whole row: per sample the same float
  // operations in the same order as ResponseF and the same first-maximum rule as a per-sample loop over the
  // classes (so the same labels), in a form GCC vectorises (the per-sample loop stayed scalar; docs/PERFORMANCE.md).
  float* const r_row = screen_r_.data();
  float* const g_row = screen_g_.data();
  float* const b_row = screen_b_.data();
  float* const best_row = screen_best_.data();
  float* const label_row = screen_label_.data();  // class + 1, or 0
  for (int gy = 0; gy < grid_h_; ++gy) {
    const std::uint8_t* row = rgb.ptr<std::uint8_t>(gy * s);
    for (int gx = 0; gx < grid_w_; ++gx) {
      const std::uint8_t* px = row + 3 * gx * s;
      r_row[gx] = px[0];
      g_row[gx] = px[1];
      b_row[gx] = px[2];
      best_row[gx] = 0.0f;
      label_row[gx] = 0.0f;
    }
    for (int c = 0; c < kNumClasses; ++c) {
      const ClassModel cm = classes_[c];  // a local copy: the compiler then knows the rows do not alias it
      const float label = static_cast<float>(c + 1);
      for (int gx = 0; gx < grid_w_; ++gx) {
        const float f = ResponseF(cm, r_row[gx], g_row[gx], b_row[gx]) - cm.t1;
        const float best = best_row[gx], old = label_row[gx];
        // take = f > best; label_row = take ? label : old, as arithmetic on a 0/1 factor (exact for these small
        // integers) because GCC 12 does not vectorise two selects on one condition.
        const float take = f > best ? 1.0f : 0.0f;
        best_row[gx] = f > best ? f : best;
        label_row[gx] = old + take * (label - old);
      }
    }
    std::uint8_t* out = &labels_[static_cast<size_t>(gy) * grid_w_];
    for (int gx = 0; gx < grid_w_; ++gx) out[gx] = static_cast<std::uint8_t>(label_row[gx]);
  }
  // 2. 8-connected components of one class; 3. measure each.
  for (int gy = 0; gy < grid_h_; ++gy) {
    for (int gx = 0; gx < grid_w_; ++gx) {
      const size_t idx = static_cast<size_t>(gy) * grid_w_ + gx;
      const std::uint8_t label = labels_[idx];
      if (label == 0 || (label & 0x80) != 0) continue;
      ++stats.components;
      int x0 = gx, x1 = gx, y0 = gy, y1 = gy, count = 0;
      stack_.clear();
      stack_.push_back(static_cast<int>(idx));
      labels_[idx] |= 0x80;
      while (!stack_.empty()) {
        const int k = stack_.back();
        stack_.pop_back();
        ++count;
        const int cx = k % grid_w_, cy = k / grid_w_;
        x0 = std::min(x0, cx);
        x1 = std::max(x1, cx);
        y0 = std::min(y0, cy);
        y1 = std::max(y1, cy);
        for (int dy = -1; dy <= 1; ++dy) {
          const int ny = cy + dy;
          if (ny < 0 || ny >= grid_h_) continue;
          for (int dx = -1; dx <= 1; ++dx) {
            const int nx = cx + dx;
            if (nx < 0 || nx >= grid_w_) continue;
            const size_t n = static_cast<size_t>(ny) * grid_w_ + nx;
            if (labels_[n] == label) {
              labels_[n] |= 0x80;
              stack_.push_back(static_cast<int>(n));
            }
          }
        }
      }
      if (count < params_.min_core_samples) continue;
      if (static_cast<int>(blobs->size()) >= params_.max_blobs) {
        ++stats.overflow;
        continue;
      }
      const cv::Rect core(x0 * s, y0 * s, (x1 - x0) * s + 1, (y1 - y0) * s + 1);
      Blob blob;
      MeasureBlob(rgb, label - 1, core, &blob);
      blob.cls = static_cast<LandmarkClass>(label);
      if (!blob.complete) ++stats.rejected;
      blobs->push_back(blob);
    }
  }
  stats.blobs = static_cast<int>(blobs->size());
  return stats;
}

void BlobDetector::MeasureBlob(const cv::Mat& rgb, int cls, const cv::Rect& core, Blob* out) const {
  const int m = margin_px_;
  const cv::Rect wanted(core.x - m, core.y - m, core.width + 2 * m, core.height + 2 * m);
  const cv::Rect win = wanted & cv::Rect(0, 0, rgb.cols, rgb.rows);
  out->window = win;
  // Moments about the window's centre (small coordinates keep the sums well conditioned).
  const double ox = win.x + 0.5 * (win.width - 1), oy = win.y + 0.5 * (win.height - 1);
  double s00 = 0, s10 = 0, s01 = 0, s20 = 0, s11 = 0, s02 = 0, s30 = 0, s21 = 0, s12 = 0, s03 = 0;
  float edge_max = 0.0f, border_max = 0.0f;
  for (int y = win.y; y < win.y + win.height; ++y) {
    const std::uint8_t* row = rgb.ptr<std::uint8_t>(y);
    const double dy = y - oy;
    const bool edge_row = (y == win.y || y == win.y + win.height - 1);
    const bool border_row = (y == 0 || y == rgb.rows - 1);
    double r0 = 0, r1 = 0, r2 = 0, r3 = 0;  // sums over the row of w, w dx, w dx^2, w dx^3
    for (int x = win.x; x < win.x + win.width; ++x) {
      const std::uint8_t* px = row + 3 * x;
      const float w = CoverageWeight(cls, px[0], px[1], px[2]);
      if (w == 0.0f) continue;
      const bool edge = edge_row || x == win.x || x == win.x + win.width - 1;
      if (edge) {
        const bool border = border_row || x == 0 || x == rgb.cols - 1;
        if (border) border_max = std::max(border_max, w);
        else edge_max = std::max(edge_max, w);
      }
      const double dx = x - ox;
      const double wd = w;
      r0 += wd;
      r1 += wd * dx;
      r2 += wd * dx * dx;
      r3 += wd * dx * dx * dx;
    }
    s00 += r0;
    s10 += r1;
    s01 += r0 * dy;
    s20 += r2;
    s11 += r1 * dy;
    s02 += r0 * dy * dy;
    s30 += r3;
    s21 += r2 * dy;
    s12 += r1 * dy * dy;
    s03 += r0 * dy * dy * dy;
  }
  out->area_px2 = s00;
  // Background noise reaches about 0.1 (4 sigma); a cut or a merged neighbour gives far more.
  out->touches_border = border_max > 0.3f;
  out->overflows = edge_max > 0.3f;
  if (s00 <= 0.0) {
    out->complete = false;
    return;
  }
  const double mx = s10 / s00, my = s01 / s00;
  const double e20 = s20 / s00, e11 = s11 / s00, e02 = s02 / s00;
  const double mu20 = e20 - mx * mx, mu11 = e11 - mx * my, mu02 = e02 - my * my;
  const double mu30 = s30 / s00 - 3 * mx * e20 + 2 * mx * mx * mx;
  const double mu03 = s03 / s00 - 3 * my * e02 + 2 * my * my * my;
  const double mu21 = s21 / s00 - 2 * mx * e11 - my * e20 + 2 * mx * mx * my;
  const double mu12 = s12 / s00 - 2 * my * e11 - mx * e02 + 2 * my * my * mx;
  out->centre_px = Eigen::Vector2d(ox + mx, oy + my);
  out->cov_px2 << mu20, mu11, mu11, mu02;
  const double sigma2 = 0.5 * (mu20 + mu02);
  out->asymmetry = sigma2 > 0.0 ? std::sqrt(mu30 * mu30 + 3 * mu21 * mu21 + 3 * mu12 * mu12 + mu03 * mu03) /
                                      (sigma2 * std::sqrt(sigma2))
                                : 1e9;
  // Shape check against the image a whole sphere would have at this centroid: the ellipse of a small sphere seen
  // at angle theta off the optical axis is stretched by 1 / cos(theta) along the radial direction e_r, so its
  // second moments are proportional to S = I + tan^2(theta) e_r e_r^T whatever the depth. Whitened by S^-1/2,
  // a whole sphere's moments are isotropic; a sphere cut by a chord loses extent across the cut first
  // (anisotropy ~ 2 * centroid shift / radius, to first order in the cut area), so
  //     shape_error = anisotropy * radius / 2   [px]
  // estimates the centroid shift the cut caused and is compared with max_shape_error_px.
  const double u = (out->centre_px.x() - intrinsics_.cx_px) / intrinsics_.fx_px;
  const double v = (out->centre_px.y() - intrinsics_.cy_px) / intrinsics_.fy_px;
  const double t2 = u * u + v * v;  // tan^2(theta)
  Eigen::Matrix2d W = Eigen::Matrix2d::Identity();
  if (t2 > 1e-12) {
    const Eigen::Vector2d e_r = Eigen::Vector2d(u, v) / std::sqrt(t2);
    W += (1.0 / std::sqrt(1.0 + t2) - 1.0) * e_r * e_r.transpose();  // S^-1/2
  }
  const Eigen::Matrix2d M = W * out->cov_px2 * W;
  const double tr = M(0, 0) + M(1, 1);
  const double diff = std::sqrt((M(0, 0) - M(1, 1)) * (M(0, 0) - M(1, 1)) + 4.0 * M(0, 1) * M(0, 1));
  out->anisotropy = tr > 0.0 ? diff / tr : 1.0;
  out->shape_error_px = 0.5 * out->anisotropy * std::sqrt(s00 / M_PI);
  out->complete = !out->touches_border && !out->overflows && s00 >= params_.min_area_px2 &&
                  s00 <= params_.max_area_px2 && out->shape_error_px <= params_.max_shape_error_px &&
                  out->asymmetry <= params_.max_asymmetry && out->centre_px.allFinite();
}

}  // namespace hfv::vision
