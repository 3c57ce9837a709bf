#include "control/marker_height.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace hfv::control {

namespace {

using frames::Mat3;
using frames::Vec3;
using Mat7 = Eigen::Matrix<double, 7, 7>;
using Vec7 = Eigen::Matrix<double, 7, 1>;

void RequirePositive(const char* name, double v) {
  if (!(v > 0.0) || !std::isfinite(v)) {
    throw std::invalid_argument(std::string("MarkerHeightParams.") + name + " = " + std::to_string(v) + ": expected > 0");
  }
}

}  // namespace

MarkerHeightEstimator::MarkerHeightEstimator(const MarkerHeightParams& params, const frames::Pose& X_CR_told,
                                             const std::array<frames::Vec3, 4>& corners_P)
    : p_(params), X_CR_told_(X_CR_told), corners_P_(corners_P) {
  RequirePositive("told_height_m", p_.told_height_m);
  RequirePositive("prior_height_sigma_m", p_.prior_height_sigma_m);
  RequirePositive("prior_rotation_sigma_rad", p_.prior_rotation_sigma_rad);
  RequirePositive("prior_translation_sigma_m", p_.prior_translation_sigma_m);
  RequirePositive("across_sigma_m", p_.across_sigma_m);
  RequirePositive("along_sigma_m", p_.along_sigma_m);
  RequirePositive("independent_samples", p_.independent_samples);
  if (p_.iterations < 1 || p_.iterations > 20) {
    throw std::invalid_argument("MarkerHeightParams.iterations = " + std::to_string(p_.iterations) + ": expected 1..20");
  }
  if (!frames::IsValidPose(X_CR_told_)) throw std::invalid_argument("MarkerHeightEstimator: X_CR_told is not a valid pose");
  for (const auto& c : corners_P_) {
    if (!c.allFinite()) throw std::invalid_argument("MarkerHeightEstimator: non-finite plate corner");
  }
}

bool MarkerHeightEstimator::Add(const frames::Pose& X_RT, const std::array<frames::Vec3, 4>& centres_C) {
  if (!X_RT.matrix().allFinite()) return false;
  for (const auto& c : centres_C) {
    if (!c.allFinite() || !(c.z() > 0.0)) return false;
  }
  samples_[next_] = Sample{X_RT, centres_C, false, frames::Pose::Identity()};
  next_ = (next_ + 1) % kCapacity;
  count_ = std::min(count_ + 1, kCapacity);
  return true;
}

bool MarkerHeightEstimator::Add(const frames::Pose& X_RT, const std::array<frames::Vec3, 4>& centres_C,
                                const frames::Pose& X_CC0) {
  if (!X_CC0.matrix().allFinite()) return false;
  const size_t at = next_;
  if (!Add(X_RT, centres_C)) return false;
  samples_[at].moved = true;
  samples_[at].X_CC0 = X_CC0;
  return true;
}

bool MarkerHeightEstimator::Solve(MarkerHeightEstimate* out) const {
  if (count_ == 0) return false;
  // Parameters x = (rotation correction in C, translation correction in C, h); X_CR = (Exp(x_r) R_told, t_told + x_t).
  Vec7 x = Vec7::Zero();
  x(6) = p_.told_height_m;
  Vec7 prior_info;
  const double r2 = p_.prior_rotation_sigma_rad * p_.prior_rotation_sigma_rad;
  const double t2 = p_.prior_translation_sigma_m * p_.prior_translation_sigma_m;
  prior_info << 1.0 / r2, 1.0 / r2, 1.0 / r2, 1.0 / t2, 1.0 / t2, 1.0 / t2,
      1.0 / (p_.prior_height_sigma_m * p_.prior_height_sigma_m);
  Vec7 prior_mean = Vec7::Zero();
  prior_mean(6) = p_.told_height_m;
  // Consecutive frames' errors are correlated: their information counts as from independent_samples at most.
  const double scale = std::min(1.0, p_.independent_samples / static_cast<double>(count_));
  const double w_across = scale / (p_.across_sigma_m * p_.across_sigma_m);
  const double w_along = scale / (p_.along_sigma_m * p_.along_sigma_m);
  Mat7 H;
  Eigen::LDLT<Mat7> ldlt;
  double sum_across2 = 0.0;
  for (int it = 0; it <= p_.iterations; ++it) {
    const Mat3 R = frames::ExpSO3(x.head<3>()) * X_CR_told_.linear();
    const Vec3 t = X_CR_told_.translation() + x.segment<3>(3);
    H = prior_info.asDiagonal();
    Vec7 g = prior_info.cwiseProduct(prior_mean - x);
    sum_across2 = 0.0;
    for (size_t s = 0; s < count_; ++s) {
      const Sample& sm = samples_[s];
      const Vec3 axis_C = R * sm.X_RT.linear().col(2);
      for (size_t j = 0; j < 4; ++j) {
        const Vec3 y_R = sm.X_RT * Vec3(corners_P_[j].x(), corners_P_[j].y(), -x(6));
        const Vec3 Ry = R * y_R;
        Vec3 q = Ry + t;
        Eigen::Matrix<double, 3, 7> J;
        J.block<3, 3>(0, 0) = -frames::Skew(Ry);  // d q / d (a rotation applied in C0)
        J.block<3, 3>(0, 3) = Mat3::Identity();
        J.col(6) = -axis_C;
        if (sm.moved) {  // the prediction in C0, carried into this sample's camera
          q = sm.X_CC0 * q;
          J = sm.X_CC0.linear() * J;
        }
        const Vec3 r = sm.centres_C[j] - q;
        const Vec3 los = q.normalized();
        const Mat3 across = Mat3::Identity() - los * los.transpose();
        const Mat3 W = w_across * across + w_along * (los * los.transpose());
        H.noalias() += J.transpose() * W * J;
        g.noalias() += J.transpose() * W * r;
        sum_across2 += (across * r).squaredNorm();
      }
    }
    ldlt.compute(H);
    if (ldlt.info() != Eigen::Success) return false;
    if (it == p_.iterations) break;  // the last pass only evaluates the solution
    const Vec7 dx = ldlt.solve(g);
    if (!dx.allFinite()) return false;
    x += dx;
  }
  const Vec7 e6 = Vec7::Unit(6);
  const double var_h = ldlt.solve(e6)(6);
  if (!(var_h > 0.0) || !x.allFinite()) return false;
  // The spread of the tool axis over the samples.
  Vec3 mean_axis = Vec3::Zero();
  for (size_t s = 0; s < count_; ++s) mean_axis += samples_[s].X_RT.linear().col(2);
  mean_axis.normalize();
  double sum_angle2 = 0.0;
  for (size_t s = 0; s < count_; ++s) {
    const double c = std::clamp(samples_[s].X_RT.linear().col(2).dot(mean_axis), -1.0, 1.0);
    sum_angle2 += std::acos(c) * std::acos(c);
  }
  out->height_m = x(6);
  out->sigma_m = std::sqrt(var_h);
  out->axis_spread_rad = std::sqrt(sum_angle2 / static_cast<double>(count_));
  out->rotation_C = x.head<3>();
  out->translation_C = x.segment<3>(3);
  out->rms_across_m = std::sqrt(sum_across2 / (4.0 * static_cast<double>(count_)));
  out->samples = count_;
  return true;
}

}  // namespace hfv::control
