#include "vision/quartet.hpp"

#include <Eigen/Dense>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>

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

// IPPE on ordered points: up to two poses.
int SolveIppe(const camera::PinholeCamera& camera, const std::array<Vec2, 4>& corners,
              const std::array<Vec2, 4>& ordered_px, std::array<frames::Pose, 2>* poses) {
  const camera::Intrinsics& k = camera.intrinsics();
  std::vector<cv::Point3d> obj(4);
  std::vector<cv::Point2d> img(4);
  for (int i = 0; i < 4; ++i) {
    obj[i] = cv::Point3d(corners[i].x(), corners[i].y(), 0.0);
    img[i] = cv::Point2d(ordered_px[i].x(), ordered_px[i].y());
  }
  const cv::Matx33d K(k.fx_px, 0, k.cx_px, 0, k.fy_px, k.cy_px, 0, 0, 1);
  std::vector<cv::Mat> rvecs, tvecs;
  int n = 0;
  try {
    n = cv::solvePnPGeneric(obj, img, K, cv::noArray(), rvecs, tvecs, false, cv::SOLVEPNP_IPPE);
  } catch (const cv::Exception&) {
    return 0;
  }
  n = std::min(n, 2);
  for (int s = 0; s < n; ++s) {
    cv::Matx33d R;
    cv::Rodrigues(rvecs[s], R);
    frames::Pose X = frames::Pose::Identity();
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) X.linear()(r, c) = R(r, c);
      X.translation()(r) = tvecs[s].at<double>(r);
    }
    (*poses)[s] = X;
  }
  return n;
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
  const int n = SolveIppe(camera, corners, ordered, &poses);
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

}  // namespace hfv::vision
