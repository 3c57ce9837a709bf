#include "vision/quartet.hpp"

#include <Eigen/Dense>
#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <vector>

namespace hfv::vision {

namespace {

using Vec2 = Eigen::Vector2d;

// The 24 permutations of {0, 1, 2, 3}.
std::array<std::array<int, 4>, 24> MakePermutations() {
  std::array<std::array<int, 4>, 24> out{};
  std::array<int, 4> p{{0, 1, 2, 3}};
  int n = 0;
  do {
    out[n++] = p;
  } while (std::next_permutation(p.begin(), p.end()));
  return out;
}
const std::array<std::array<int, 4>, 24> kPermutations = MakePermutations();

// Exact homography of 4 correspondences model (X, Y) -> image (x, y), h33 = 1. False if singular.
bool Homography4(const std::array<Vec2, 4>& model, const std::array<Vec2, 4>& image, const std::array<int, 4>& perm,
                 Eigen::Matrix3d* H) {
  Eigen::Matrix<double, 8, 8> A;
  Eigen::Matrix<double, 8, 1> b;
  for (int i = 0; i < 4; ++i) {
    const double X = model[i].x(), Y = model[i].y();
    const double x = image[perm[i]].x(), y = image[perm[i]].y();
    A.row(2 * i) << X, Y, 1, 0, 0, 0, -x * X, -x * Y;
    A.row(2 * i + 1) << 0, 0, 0, X, Y, 1, -y * X, -y * Y;
    b(2 * i) = x;
    b(2 * i + 1) = y;
  }
  Eigen::FullPivLU<Eigen::Matrix<double, 8, 8>> lu(A);
  if (!lu.isInvertible()) return false;
  const Eigen::Matrix<double, 8, 1> h = lu.solve(b);
  *H << h(0), h(1), h(2), h(3), h(4), h(5), h(6), h(7), 1.0;
  return H->allFinite();
}

// Distance of the homography's first two columns from a scaled rotation's.
double MetricError(const Eigen::Matrix3d& H) {
  const Eigen::Vector3d h1 = H.col(0), h2 = H.col(1);
  const double n1 = h1.squaredNorm(), n2 = h2.squaredNorm();
  if (!(n1 > 0.0 && n2 > 0.0)) return 1e9;
  const double c = h1.dot(h2) / std::sqrt(n1 * n2);
  const double d = (n1 - n2) / (n1 + n2);
  return c * c + d * d;
}

struct PoseResidual {
  frames::Pose X_CQ = frames::Pose::Identity();
  double residual_px = 1e9;
  bool facing = false;
};

double Residual(const camera::PinholeCamera& camera, const frames::Pose& X_CQ, const std::array<Vec2, 4>& corners,
                double radius, const std::array<Vec2, 4>& measured_ordered) {
  std::array<Vec2, 4> pred;
  if (!QuartetImage(camera, X_CQ, corners, radius, &pred)) return 1e9;
  double sum = 0.0;
  for (int i = 0; i < 4; ++i) sum += (pred[i] - measured_ordered[i]).squaredNorm();
  return std::sqrt(sum / 4.0);
}

bool Facing(const frames::Pose& X) {
  return X.linear().col(2).dot(X.translation()) > 0.0 && X.translation().z() > 0.0;
}

// The pose of an ordered assignment by the rule of the header; -1 if none qualifies.
struct Choice {
  bool ok = false;
  PoseResidual chosen;
  PoseResidual other;
};

Choice ChoosePose(const camera::PinholeCamera& camera, const std::array<Vec2, 4>& corners, double radius,
                  const std::array<Vec2, 4>& ordered, const frames::Vec3* expected, const QuartetParams& p) {
  Choice out;
  std::array<frames::Pose, 2> poses;
  const int n = IppePoses(camera, corners, ordered, &poses);
  std::array<PoseResidual, 2> pr;
  for (int s = 0; s < n; ++s) {
    pr[s].X_CQ = poses[s];
    pr[s].facing = Facing(poses[s]);
    pr[s].residual_px = Residual(camera, poses[s], corners, radius, ordered);
  }
  int best = -1;
  for (int s = 0; s < n; ++s) {
    if (!pr[s].facing) continue;
    if (expected != nullptr) {
      const double angle = std::acos(std::clamp(pr[s].X_CQ.linear().col(2).dot(*expected), -1.0, 1.0));
      if (angle > p.max_normal_error_rad) continue;
      if (best < 0 || pr[s].X_CQ.linear().col(2).dot(*expected) > pr[best].X_CQ.linear().col(2).dot(*expected)) {
        best = s;
      }
    } else if (best < 0 || pr[s].residual_px < pr[best].residual_px) {
      best = s;
    }
  }
  if (best < 0) return out;
  if (expected == nullptr && p.use_side && n == 2 && pr[1 - best].facing) {
    // The side rule: the pose whose outward normal (-z) leans toward side_point_C, unless the other fits clearly
    // better.
    auto lean = [&](const PoseResidual& q) {
      const frames::Vec3 to = p.side_point_C - q.X_CQ.translation();
      return to.norm() > 0.0 ? -q.X_CQ.linear().col(2).dot(to.normalized()) : 0.0;
    };
    const int side = lean(pr[0]) >= lean(pr[1]) ? 0 : 1;
    const double r_side = pr[side].residual_px, r_other = pr[1 - side].residual_px;
    const bool other_clearly_better = r_other * p.side_keep_ratio < r_side && r_other + p.side_keep_px < r_side;
    best = other_clearly_better ? 1 - side : side;
  }
  out.ok = true;
  out.chosen = pr[best];
  if (n == 2) out.other = pr[1 - best];
  return out;
}

}  // namespace

void ValidateQuartetParams(const QuartetParams& p) {
  auto reject = [](const std::string& f, double v, const std::string& e) {
    std::ostringstream s;
    s << "quartet params: " << f << " = " << v << ", expected " << e;
    throw std::invalid_argument(s.str());
  };
  if (!(p.max_residual_px > 0.0)) reject("max_residual_px", p.max_residual_px, "> 0");
  if (!(p.min_ambiguity_ratio >= 1.0)) reject("min_ambiguity_ratio", p.min_ambiguity_ratio, ">= 1");
  if (!(p.min_second_residual_px >= 0.0)) reject("min_second_residual_px", p.min_second_residual_px, ">= 0");
  if (p.candidates < 2 || p.candidates > 24) reject("candidates", p.candidates, "2..24");
  if (!(p.max_normal_error_rad > 0.0 && p.max_normal_error_rad < M_PI / 2)) {
    reject("max_normal_error_rad", p.max_normal_error_rad, "in (0, pi/2)");
  }
  if (p.use_side && !p.side_point_C.allFinite()) reject("side_point_C", p.side_point_C.norm(), "finite");
  if (!(p.side_keep_ratio >= 1.0)) reject("side_keep_ratio", p.side_keep_ratio, ">= 1");
  if (!(p.side_keep_px >= 0.0)) reject("side_keep_px", p.side_keep_px, ">= 0 px");
}

bool QuartetImage(const camera::PinholeCamera& camera, const frames::Pose& X_CQ, const std::array<Vec2, 4>& corners,
                  double radius_m, std::array<Vec2, 4>* centres_px) {
  for (int i = 0; i < 4; ++i) {
    camera::SphereImage img;
    const frames::Vec3 p = X_CQ * frames::Vec3(corners[i].x(), corners[i].y(), 0.0);
    if (camera::ProjectSphere(camera, p, radius_m, &img) != camera::SphereStatus::kOk) return false;
    (*centres_px)[i] = img.centre_px;
  }
  return true;
}

int IppePoses(const camera::PinholeCamera& camera, const std::array<Vec2, 4>& corners_m,
              const std::array<Vec2, 4>& image_px, std::array<frames::Pose, 2>* poses) {
  const camera::Intrinsics& k = camera.intrinsics();
  // Model centred on its centroid c; image points in normalised coordinates.
  const Vec2 c = (corners_m[0] + corners_m[1] + corners_m[2] + corners_m[3]) / 4.0;
  std::array<Vec2, 4> model, norm;
  for (int i = 0; i < 4; ++i) {
    model[i] = corners_m[i] - c;
    norm[i] = Vec2((image_px[i].x() - k.cx_px) / k.fx_px, (image_px[i].y() - k.cy_px) / k.fy_px);
  }
  static const std::array<int, 4> kInOrder{{0, 1, 2, 3}};
  Eigen::Matrix3d H;
  if (!Homography4(model, norm, kInOrder, &H)) return 0;
  // The centroid's image v = (p, q) and the homography's Jacobian there (h33 = 1).
  const double p = H(0, 2), q = H(1, 2);
  Eigen::Matrix2d J;
  J << H(0, 0) - H(2, 0) * p, H(0, 1) - H(2, 1) * p, H(1, 0) - H(2, 0) * q, H(1, 1) - H(2, 1) * q;
  // With Rv taking e_z onto the viewing direction of v, a pose's first two columns R12 satisfy
  // J = [I | -v] R12 / t_z = B (Rv^T R12)_top / t_z: the top 2x2 of Rv^T R12 is A / sigma_max(A), A = B^-1 J,
  // and its bottom row b is fixed by orthonormality up to its sign: the two poses.
  const Eigen::Matrix3d Rv =
      Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), Eigen::Vector3d(p, q, 1.0)).toRotationMatrix();
  Eigen::Matrix<double, 2, 3> M;
  M << 1.0, 0.0, -p, 0.0, 1.0, -q;
  const Eigen::Matrix2d B = M * Rv.leftCols<2>();
  if (!(std::abs(B.determinant()) > 1e-12)) return 0;
  const Eigen::Matrix2d A = B.inverse() * J;
  const double sigma = Eigen::JacobiSVD<Eigen::Matrix2d>(A).singularValues()(0);
  if (!(sigma > 0.0) || !std::isfinite(sigma)) return 0;
  const Eigen::Matrix2d R22 = A / sigma;
  const Eigen::Matrix2d C = Eigen::Matrix2d::Identity() - R22.transpose() * R22;
  const double b0 = std::sqrt(std::max(0.0, C(0, 0)));
  const double b1 = std::copysign(std::sqrt(std::max(0.0, C(1, 1))), C(0, 1));
  std::array<double, 2> error{};
  for (int s = 0; s < 2; ++s) {
    const double sign = s == 0 ? 1.0 : -1.0;
    const Eigen::Vector3d q0(R22(0, 0), R22(1, 0), sign * b0), q1(R22(0, 1), R22(1, 1), sign * b1);
    Eigen::Matrix3d Q;
    Q.col(0) = q0.normalized();
    Q.col(1) = (q1 - Q.col(0).dot(q1) * Q.col(0)).normalized();
    Q.col(2) = Q.col(0).cross(Q.col(1));
    const Eigen::Matrix3d R = Rv * Q;
    // Translation by linear least squares over the four points: [1 0 -u; 0 1 -v] (R x + t) = 0.
    Eigen::Matrix3d N = Eigen::Matrix3d::Zero();
    Eigen::Vector3d rhs = Eigen::Vector3d::Zero();
    std::array<Eigen::Vector3d, 4> X;
    for (int i = 0; i < 4; ++i) {
      X[i] = R * Eigen::Vector3d(model[i].x(), model[i].y(), 0.0);
      const Eigen::Vector3d a1(1.0, 0.0, -norm[i].x()), a2(0.0, 1.0, -norm[i].y());
      N += a1 * a1.transpose() + a2 * a2.transpose();
      rhs -= a1 * a1.dot(X[i]) + a2 * a2.dot(X[i]);
    }
    const Eigen::Vector3d t = N.ldlt().solve(rhs);
    if (!t.allFinite()) return 0;
    for (int i = 0; i < 4; ++i) {
      const Eigen::Vector3d P = X[i] + t;
      error[s] += (Vec2(P.x() / P.z(), P.y() / P.z()) - norm[i]).squaredNorm();
    }
    frames::Pose& X_CQ = (*poses)[s];
    X_CQ = frames::Pose::Identity();
    X_CQ.linear() = R;
    X_CQ.translation() = t - R * Eigen::Vector3d(c.x(), c.y(), 0.0);
  }
  if (error[1] < error[0]) std::swap((*poses)[0], (*poses)[1]);
  return 2;
}

QuartetTrack TrackQuartet(const camera::PinholeCamera& camera, const frames::Pose& prior,
                          const std::array<Vec2, 3>& points_px, const std::array<int, 3>& corner_of,
                          const std::array<Vec2, 4>& corners_m, double radius_m, double prior_scale_m,
                          double prior_scale_rad) {
  QuartetTrack out;
  for (int k = 0; k < 3; ++k) {
    if (!points_px[k].allFinite() || corner_of[k] < 0 || corner_of[k] > 3) return out;
  }
  using Vec6 = Eigen::Matrix<double, 6, 1>;
  using Vec12 = Eigen::Matrix<double, 12, 1>;
  // X(d) = (R(d_w) R_prior, t_prior + d_v): d in camera axes.
  auto pose_of = [&](const Vec6& d) {
    frames::Pose X = frames::Pose::Identity();
    const frames::Vec3 w = d.tail<3>();
    const double angle = w.norm();
    const Eigen::Matrix3d R = angle > 0 ? Eigen::AngleAxisd(angle, w / angle).toRotationMatrix()
                                        : Eigen::Matrix3d::Identity();
    X.linear() = R * prior.linear();
    X.translation() = prior.translation() + d.head<3>();
    return X;
  };
  // Residuals: 6 image rows [px], then 6 prior rows (d / scale, in px).
  auto residual = [&](const Vec6& d, Vec12* r) {
    const frames::Pose X = pose_of(d);
    for (int k = 0; k < 3; ++k) {
      const Vec2& c = corners_m[corner_of[k]];
      camera::SphereImage img;
      if (camera::ProjectSphere(camera, X * frames::Vec3(c.x(), c.y(), 0.0), radius_m, &img) !=
          camera::SphereStatus::kOk) {
        return false;
      }
      r->segment<2>(2 * k) = img.centre_px - points_px[k];
    }
    r->segment<3>(6) = d.head<3>() / prior_scale_m;
    r->segment<3>(9) = d.tail<3>() / prior_scale_rad;
    return true;
  };
  Vec6 d = Vec6::Zero();
  Vec12 r;
  if (!residual(d, &r)) return out;
  for (int it = 0; it < 10; ++it) {
    Eigen::Matrix<double, 12, 6> J;
    for (int j = 0; j < 6; ++j) {
      const double h = j < 3 ? 1e-7 : 1e-6;
      Vec6 dp = d, dm = d;
      dp(j) += h;
      dm(j) -= h;
      Vec12 rp, rm;
      if (!residual(dp, &rp) || !residual(dm, &rm)) return out;
      J.col(j) = (rp - rm) / (2 * h);
    }
    const Vec6 step = (J.transpose() * J).ldlt().solve(-J.transpose() * r);
    if (!step.allFinite()) return out;
    d += step;
    if (!residual(d, &r)) return out;
    if (step.head<3>().norm() < 1e-9 && step.tail<3>().norm() < 1e-8) break;
  }
  out.X_CQ = pose_of(d);
  out.residual_px = std::sqrt(r.head<6>().squaredNorm() / 3.0);
  out.step_m = d.head<3>().norm();
  out.step_rad = d.tail<3>().norm();
  out.ok = Facing(out.X_CQ);
  return out;
}

QuartetFit FitQuartet(const camera::PinholeCamera& camera, const std::array<Vec2, 4>& points_px,
                      const std::array<Vec2, 4>& corners_m, double radius_m, const frames::Vec3* expected_normal_C,
                      const QuartetParams& params) {
  QuartetFit fit;
  for (const Vec2& p : points_px) {
    if (!p.allFinite()) return fit;
  }
  const camera::Intrinsics& k = camera.intrinsics();
  std::array<Vec2, 4> norm;
  for (int i = 0; i < 4; ++i) {
    norm[i] = Vec2((points_px[i].x() - k.cx_px) / k.fx_px, (points_px[i].y() - k.cy_px) / k.fy_px);
  }
  // 1. Rank the 24 assignments.
  std::array<std::pair<double, int>, 24> ranked;
  for (int a = 0; a < 24; ++a) {
    Eigen::Matrix3d H;
    ranked[a] = {Homography4(corners_m, norm, kPermutations[a], &H) ? MetricError(H) : 1e9, a};
  }
  const int nc = params.candidates;
  std::partial_sort(ranked.begin(), ranked.begin() + nc, ranked.end());
  // 2. IPPE on the best candidates.
  int best = -1;
  double best_res = 1e9, second_res = 1e9;
  Choice best_choice;
  for (int c = 0; c < nc; ++c) {
    const std::array<int, 4>& perm = kPermutations[ranked[c].second];
    std::array<Vec2, 4> ordered;
    for (int i = 0; i < 4; ++i) ordered[i] = points_px[perm[i]];
    const Choice ch = ChoosePose(camera, corners_m, radius_m, ordered, expected_normal_C, params);
    const double res = ch.ok ? ch.chosen.residual_px : 1e9;
    if (res < best_res) {
      second_res = best_res;
      best_res = res;
      best = c;
      best_choice = ch;
    } else if (res < second_res) {
      second_res = res;
    }
  }
  if (best < 0 || !best_choice.ok) return fit;
  const std::array<int, 4>& perm = kPermutations[ranked[best].second];
  std::array<Vec2, 4> ordered;
  for (int i = 0; i < 4; ++i) ordered[i] = points_px[perm[i]];
  // Refine once: move the measured ellipse centres to where the sphere centres project, re-solve.
  std::array<Vec2, 4> corrected = ordered;
  bool corrected_ok = true;
  for (int i = 0; i < 4; ++i) {
    const frames::Vec3 p = best_choice.chosen.X_CQ * frames::Vec3(corners_m[i].x(), corners_m[i].y(), 0.0);
    camera::SphereImage img;
    Eigen::Vector2d proj;
    if (camera::ProjectSphere(camera, p, radius_m, &img) != camera::SphereStatus::kOk ||
        camera.Project(p, &proj) != camera::ProjectStatus::kOk) {
      corrected_ok = false;
      break;
    }
    corrected[i] = ordered[i] + (proj - img.centre_px);
  }
  if (corrected_ok) {
    const Choice refined = ChoosePose(camera, corners_m, radius_m, corrected, expected_normal_C, params);
    if (refined.ok) {
      const double res = Residual(camera, refined.chosen.X_CQ, corners_m, radius_m, ordered);
      if (res <= best_choice.chosen.residual_px * 1.5 + 1e-3) {
        best_choice = refined;
        best_choice.chosen.residual_px = res;
        if (best_choice.other.residual_px < 1e9) {
          best_choice.other.residual_px = Residual(camera, refined.other.X_CQ, corners_m, radius_m, ordered);
        }
      }
    }
  }
  fit.ok = true;
  fit.order = perm;
  fit.X_CQ = best_choice.chosen.X_CQ;
  fit.residual_px = best_choice.chosen.residual_px;
  fit.second_residual_px = second_res;
  fit.other_pose_residual_px = best_choice.other.residual_px;
  fit.other_pose_normal_C = best_choice.other.X_CQ.linear().col(2);
  fit.confident = fit.residual_px <= params.max_residual_px &&
                  second_res >= std::max(params.min_ambiguity_ratio * fit.residual_px, params.min_second_residual_px);
  return fit;
}

PoseUncertainty QuartetUncertainty(const camera::PinholeCamera& camera, const frames::Pose& X_CQ,
                                   const std::array<Vec2, 4>& corners_m, double radius_m, double sigma_px) {
  PoseUncertainty u;
  std::array<Vec2, 4> c0;
  if (!(sigma_px >= 0.0) || !QuartetImage(camera, X_CQ, corners_m, radius_m, &c0)) return u;
  Eigen::Matrix<double, 8, 6> J;
  const double h[2] = {1e-6, 1e-6};  // [m], [rad]
  for (int k = 0; k < 6; ++k) {
    frames::Vec6 xi = frames::Vec6::Zero();
    xi[k] = h[k / 3];
    std::array<Vec2, 4> c1;
    if (!QuartetImage(camera, X_CQ * frames::ExpSE3(xi), corners_m, radius_m, &c1)) return u;
    for (int i = 0; i < 4; ++i) J.block<2, 1>(2 * i, k) = (c1[i] - c0[i]) / h[k / 3];
  }
  const Eigen::Matrix<double, 6, 6> info = J.transpose() * J;
  Eigen::LDLT<Eigen::Matrix<double, 6, 6>> ldlt(info);
  if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().minCoeff() > 0.0)) return u;
  const Eigen::Matrix<double, 6, 6> cov = sigma_px * sigma_px * ldlt.solve(Eigen::Matrix<double, 6, 6>::Identity());
  const Eigen::Matrix2d tilt = cov.block<2, 2>(3, 3);  // rotations about x_Q and y_Q tilt z_Q
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(tilt);
  u.normal_sigma_rad = std::sqrt(std::max(0.0, eig.eigenvalues().maxCoeff()));
  u.position_sigma_m = std::sqrt(std::max(0.0, cov.block<3, 3>(0, 0).trace()));
  u.ok = std::isfinite(u.normal_sigma_rad) && std::isfinite(u.position_sigma_m);
  return u;
}

}  // namespace hfv::vision
