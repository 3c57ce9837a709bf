// Damped / plain pseudo-inverse of small fixed-size matrices (the 8x6 interaction matrix and its sub-blocks).
//
// Real-time safe: fixed-size Eigen types (the SVD of a fixed-size matrix keeps its workspace on the stack),
// no allocation, no throw.
#pragma once

#include <Eigen/Core>
#include <Eigen/SVD>

#include <cmath>

namespace hfv::camera {

enum class PinvStatus {
  kOk,
  kRankDeficient,  // a singular value was below rel_tol * s_max: dropped (plain) or left to the damping
  kNotFinite,      // non-finite input; the output is left unchanged
};

/// A^+ = V diag(s_i / (s_i^2 + damping^2)) U^T: the damped least-squares inverse (A^T A + damping^2 I)^-1 A^T;
/// damping = 0 gives the plain Moore-Penrose inverse, in which singular values below rel_tol * s_max count as
/// zero. damping has the units of A's entries (px per m or px per rad for an interaction matrix).
/// Optionally returns the smallest and largest singular values. Requires Rows >= Cols.
template <int Rows, int Cols>
PinvStatus PseudoInverseT(const Eigen::Matrix<double, Rows, Cols>& A, double damping,
                          Eigen::Matrix<double, Cols, Rows>* A_pinv, double* sigma_min = nullptr,
                          double* sigma_max = nullptr, double rel_tol = 1e-10) {
  static_assert(Rows >= Cols, "PseudoInverseT expects a tall or square matrix");
  if (!A.allFinite() || !std::isfinite(damping)) return PinvStatus::kNotFinite;
  const Eigen::JacobiSVD<Eigen::Matrix<double, Rows, Cols>> svd(A, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const auto& sv = svd.singularValues();  // descending
  const double s_max = sv(0);
  const double threshold = rel_tol * s_max;
  const double d2 = damping * damping;
  PinvStatus status = PinvStatus::kOk;
  Eigen::Matrix<double, Cols, 1> inv_s;
  for (int i = 0; i < Cols; ++i) {
    const double s = sv(i);
    if (s <= threshold) status = PinvStatus::kRankDeficient;
    if (d2 > 0.0) {
      inv_s(i) = s / (s * s + d2);
    } else {
      inv_s(i) = (s > threshold && s > 0.0) ? 1.0 / s : 0.0;
    }
  }
  *A_pinv = svd.matrixV() * inv_s.asDiagonal() * svd.matrixU().template leftCols<Cols>().transpose();
  if (sigma_min) *sigma_min = sv(Cols - 1);
  if (sigma_max) *sigma_max = s_max;
  return status;
}

using Mat86 = Eigen::Matrix<double, 8, 6>;
using Mat68 = Eigen::Matrix<double, 6, 8>;

/// The 8x6 case (stacked interaction matrix of 4 points), see PseudoInverseT.
PinvStatus PseudoInverse(const Mat86& A, double damping, Mat68* A_pinv, double* sigma_min = nullptr,
                         double* sigma_max = nullptr, double rel_tol = 1e-10);

}  // namespace hfv::camera
