#include "config/config.hpp"
#include "config/system_config.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <unistd.h>

namespace hfv::config {
namespace {

namespace fs = std::filesystem;

constexpr const char* kDefault = "configs/default.pbtxt";
constexpr const char* kParity = "configs/parity.pbtxt";

std::string ReadFile(const std::string& path) {
  std::ifstream in(path);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// 1-based line of the first occurrence of needle in text (0 if absent).
int LineOf(const std::string& text, const std::string& needle) {
  const auto pos = text.find(needle);
  if (pos == std::string::npos) return 0;
  return 1 + static_cast<int>(std::count(text.begin(), text.begin() + static_cast<long>(pos), '\n'));
}

// Writes variants of the shipped default config into a private temporary directory.
class ConfigFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("hfv_config_test_" + std::to_string(::getpid()) + "_" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
    base_ = ReadFile(kDefault);
    ASSERT_FALSE(base_.empty()) << "run from the repository root";
  }
  void TearDown() override { fs::remove_all(dir_); }

  std::string Write(const std::string& name, const std::string& text) {
    const std::string path = (dir_ / name).string();
    std::ofstream(path) << text;
    return path;
  }

  // The default config with the first occurrence of from replaced by to; *line gets the line of the change.
  std::string Variant(const std::string& from, const std::string& to, int* line = nullptr) {
    std::string text = base_;
    const auto pos = text.find(from);
    EXPECT_NE(pos, std::string::npos) << from;
    if (pos == std::string::npos) return text;
    text.replace(pos, from.size(), to);
    if (line != nullptr) *line = LineOf(text, to);
    return text;
  }

  // Loads path expecting a ConfigError; returns it.
  static ConfigError ExpectError(const std::string& path) {
    try {
      LoadSystemConfig(path);
    } catch (const ConfigError& e) {
      return e;
    }
    ADD_FAILURE() << "no ConfigError for " << path;
    return ConfigError(path, {});
  }

  fs::path dir_;
  std::string base_;
};

TEST_F(ConfigFileTest, WrongTypeNamesFileLineAndField) {
  int line = 0;
  const std::string path = Write("wrong_type.pbtxt", Variant("stiffness_n_per_m: 500", "stiffness_n_per_m: \"soft\"", &line));
  const ConfigError e = ExpectError(path);
  const std::string what = e.what();
  ASSERT_EQ(e.Issues().size(), 1u) << what;
  EXPECT_EQ(e.Issues()[0].line, line) << what;
  EXPECT_GT(e.Issues()[0].column, 0) << what;
  EXPECT_EQ(e.Issues()[0].field_path, "skin.stiffness_n_per_m") << what;
  EXPECT_NE(what.find(path + ":" + std::to_string(line) + ":"), std::string::npos) << what;
  EXPECT_NE(what.find("skin.stiffness_n_per_m"), std::string::npos) << what;
  EXPECT_NE(what.find("\"soft\""), std::string::npos) << what;
  EXPECT_NE(what.find("double"), std::string::npos) << what;
}

TEST_F(ConfigFileTest, OutOfRangeNamesValueAndRange) {
  int line = 0;
  const std::string path = Write("range.pbtxt", Variant("stiffness_n_per_m: 500", "stiffness_n_per_m: 5", &line));
  const ConfigError e = ExpectError(path);
  const std::string what = e.what();
  EXPECT_NE(what.find(path + ":" + std::to_string(line) + ":3: skin.stiffness_n_per_m = 5: out of range [100, 10000] N/m"),
            std::string::npos)
      << what;
}

TEST_F(ConfigFileTest, UnknownFieldNamesFullPath) {
  int line = 0;
  const std::string path = Write("unknown.pbtxt", Variant("damping_n_s_per_m: 2", "dampnig_n_s_per_m: 2", &line));
  const ConfigError e = ExpectError(path);
  const std::string what = e.what();
  ASSERT_EQ(e.Issues().size(), 1u) << what;
  EXPECT_EQ(e.Issues()[0].line, line) << what;
  EXPECT_EQ(e.Issues()[0].field_path, "skin.dampnig_n_s_per_m") << what;
  EXPECT_NE(what.find(path + ":" + std::to_string(line) + ":"), std::string::npos) << what;
  EXPECT_NE(what.find("no field named"), std::string::npos) << what;
}

TEST_F(ConfigFileTest, UnknownEnumValueNamesField) {
  int line = 0;
  const std::string path = Write("enum.pbtxt", Variant("force_mode: INTEGRAL", "force_mode: INTEGRL", &line));
  const ConfigError e = ExpectError(path);
  ASSERT_EQ(e.Issues().size(), 1u) << e.what();
  EXPECT_EQ(e.Issues()[0].line, line) << e.what();
  EXPECT_EQ(e.Issues()[0].field_path, "controller.force_mode") << e.what();
}

TEST_F(ConfigFileTest, ErrorInRepeatedElementNamesIndex) {
  // The third joint (index 2, the insertion) gets a negative velocity cap.
  int line = 0;
  const std::string path =
      Write("joint.pbtxt", Variant("velocity_limit_per_s: 0.4", "velocity_limit_per_s: -0.4", &line));
  const ConfigError e = ExpectError(path);
  const std::string what = e.what();
  EXPECT_NE(what.find(path + ":" + std::to_string(line) + ":"), std::string::npos) << what;
  EXPECT_NE(what.find("psm.joints[2].velocity_limit_per_s = -0.4: out of range (0, 20] rad/s|m/s"), std::string::npos)
      << what;
}

TEST_F(ConfigFileTest, WrongTypeInsideListNamesElement) {
  int line = 0;
  const std::string path =
      Write("list.pbtxt", Variant("k_t: [0.3, 0.3, 0.3,", "k_t: [0.3, 0.3, fast,", &line));
  const ConfigError e = ExpectError(path);
  ASSERT_EQ(e.Issues().size(), 1u) << e.what();
  EXPECT_EQ(e.Issues()[0].line, line) << e.what();
  EXPECT_EQ(e.Issues()[0].field_path, "controller.k_t[2]") << e.what();
}

TEST_F(ConfigFileTest, MissingFieldNamesSectionLine) {
  const int section_line = LineOf(base_, "skin {");
  const std::string path = Write("missing.pbtxt", Variant("damping_n_s_per_m: 2 ", "#"));
  const ConfigError e = ExpectError(path);
  const std::string what = e.what();
  ASSERT_EQ(e.Issues().size(), 1u) << what;
  EXPECT_EQ(e.Issues()[0].line, section_line) << what;
  EXPECT_NE(what.find("skin.damping_n_s_per_m: missing (required: double in [0, 20] N s/m)"), std::string::npos) << what;
}

TEST_F(ConfigFileTest, WrongElementCount) {
  const std::string path = Write("count.pbtxt", Variant("k_t: [0.3, 0.3, 0.3, 0.3, 0.3, 0.3]", "k_t: [0.3, 0.3, 0.3]"));
  const std::string what = ExpectError(path).what();
  EXPECT_NE(what.find("controller.k_t: has 3 elements, expected exactly 6"), std::string::npos) << what;
}

TEST_F(ConfigFileTest, MissingFileIsClear) {
  const std::string path = (dir_ / "no_such_config.pbtxt").string();
  const ConfigError e = ExpectError(path);
  const std::string what = e.what();
  EXPECT_EQ(e.File(), path);
  EXPECT_EQ(what.rfind(path + ": cannot open the config file", 0), 0u) << what;
  EXPECT_NE(what.find("No such file"), std::string::npos) << what;
}

TEST_F(ConfigFileTest, CrossFieldForceOrder) {
  int line = 0;
  const std::string path = Write("forces.pbtxt", Variant("f_d_n: 0.5", "f_d_n: 4", &line));
  const ConfigError e = ExpectError(path);
  const std::string what = e.what();
  EXPECT_NE(what.find(path + ":" + std::to_string(line) + ":3: task.f_d_n = 4: expected f_d_n < f_max_n = 3 N"),
            std::string::npos)
      << what;
  EXPECT_NE(what.find("task.f_d_n = 4: expected f_d_n < f_warn_n = 2 N"), std::string::npos) << what;
}

TEST_F(ConfigFileTest, CrossFieldJointLimits) {
  int line = 0;
  const std::string path =
      Write("limits.pbtxt", Variant("lower: -0.925  upper: 0.925", "lower: 0.925  upper: -0.925", &line));
  const std::string what = ExpectError(path).what();
  EXPECT_NE(what.find(path + ":" + std::to_string(line) + ":"), std::string::npos) << what;
  EXPECT_NE(what.find("psm.joints[1].upper = -0.925: must be above lower = 0.925"), std::string::npos) << what;
}

TEST_F(ConfigFileTest, SymmetricQuadrilateralRejected) {
  std::string text = Variant("corners { x_m: -0.0010  y_m: -0.0055 }", "corners { x_m: -0.006  y_m: -0.005 }");
  const auto replace = [&](const std::string& from, const std::string& to) {
    text.replace(text.find(from), from.size(), to);
  };
  replace("corners { x_m: -0.0050  y_m: -0.0030 }", "corners { x_m: 0.006  y_m: -0.005 }");
  replace("corners { x_m: -0.0025  y_m: 0.0055 }", "corners { x_m: 0.006  y_m: 0.005 }");
  replace("corners { x_m: 0.0055   y_m: 0.0080 }", "corners { x_m: -0.006  y_m: 0.005 }");  // a rectangle
  const std::string path = Write("symmetric.pbtxt", text);
  const std::string what = ExpectError(path).what();
  EXPECT_NE(what.find("landmarks.corners = asymmetry 0 m: the quadrilateral is (nearly) symmetric"), std::string::npos)
      << what;
}

TEST_F(ConfigFileTest, AllProblemsReportedTogether) {
  std::string text = Variant("stiffness_n_per_m: 500", "stiffness_n_per_m: 5");
  text.replace(text.find("rate_hz: 30 "), 12, "rate_hz: 0  ");
  const ConfigError e = ExpectError(Write("two.pbtxt", text));
  EXPECT_EQ(e.Issues().size(), 2u) << e.what();
}

TEST(Config, ShippedDefaultLoads) {
  const System s = LoadSystemConfig(kDefault);
  EXPECT_EQ(s.name(), "default");
  EXPECT_EQ(s.psm().joints_size(), 6);
  EXPECT_DOUBLE_EQ(s.task().f_d_n(), 0.5);
  EXPECT_DOUBLE_EQ(s.skin().stiffness_n_per_m(), 500);
  EXPECT_EQ(SpotFrames(s.spots(), s.skin()).size(), 5u);
  EXPECT_EQ(s.controller().force_mode(), INTEGRAL);
  EXPECT_EQ(s.features().source(), IMAGE);
  EXPECT_EQ(s.features().depth_source(), DEPTH_PNP);
  EXPECT_EQ(s.dds().profiles_file(), "configs/dds/hfv_profiles.xml");
}

TEST(Config, ShippedParityLoads) {
  const System s = LoadSystemConfig(kParity);
  EXPECT_EQ(s.name(), "parity");
  EXPECT_DOUBLE_EQ(s.task().f_d_n(), 0);
  EXPECT_EQ(s.task().spots_to_visit(), 4u);
  EXPECT_EQ(SpotFrames(s.spots(), s.skin()).size(), 5u);
  EXPECT_EQ(s.ik().mode(), SINGLE_STEP);
  EXPECT_DOUBLE_EQ(s.ik().alpha(5), 0);  // q6 frozen
  EXPECT_DOUBLE_EQ(s.ik().alpha(3), 0.063 * 1.2);
  EXPECT_EQ(s.features().source(), ORACLE);
  EXPECT_EQ(s.features().depth_source(), DEPTH_TRUTH);
  EXPECT_EQ(s.controller().force_mode(), PROPORTIONAL);
  EXPECT_FALSE(s.controller().use_sensor_to_camera_transform());
  EXPECT_DOUBLE_EQ(s.controller().k_t(5), 0.9 * 5.5e-1);
}

TEST(Config, PrintedTextReadsBackEqual) {
  const System s = LoadSystemConfig(kDefault);
  const std::string text = ToText(s);
  System back;
  ParseTextProto(text, "<printed>", &back, [](const google::protobuf::Message& m, IssueList& issues) {
    CheckSystem(static_cast<const System&>(m), issues);
  });
  EXPECT_EQ(back.SerializeAsString(), s.SerializeAsString());
  EXPECT_NE(text.find("stiffness_n_per_m: 500"), std::string::npos);
}

TEST(Config, ValidateModifiedInCode) {
  System s = LoadSystemConfig(kDefault);
  for (double k : {200.0, 500.0, 2000.0}) {  // the bar's stiffness range is accepted
    s.mutable_skin()->set_stiffness_n_per_m(k);
    EXPECT_NO_THROW(ValidateSystemOrThrow(s, "test"));
  }
  s.mutable_controller()->set_integral_gain_m_per_n(0.0015);  // loop gain 0.0015 * 2000 = 3: unstable
  try {
    ValidateSystemOrThrow(s, "test");
    ADD_FAILURE() << "no error";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("test: controller.integral_gain_m_per_n = 0.0015: loop gain"), std::string::npos)
        << e.what();
  }
}

// Runs the validation expecting an issue at `field` whose message contains `text`; prints the message.
void ExpectIssue(const System& s, const std::string& field, const std::string& text) {
  try {
    ValidateSystemOrThrow(s, "test");
    ADD_FAILURE() << "no error, expected one at " << field;
  } catch (const ConfigError& e) {
    std::printf("%s\n", e.what());
    bool found = false;
    for (const auto& issue : e.Issues()) found = found || issue.field_path == field;
    EXPECT_TRUE(found) << e.what();
    EXPECT_NE(std::string(e.what()).find(text), std::string::npos) << e.what();
  }
}

// docs/METHOD.md §Gain: the bar covers 200-2000 N/m, so a loop gain stable at the configured 500 N/m but unstable at
// 2000 N/m is rejected, naming the field.
TEST(Config, LoopGainCheckedOverTheBarsStiffnessRange) {
  System s = LoadSystemConfig(kDefault);
  ASSERT_DOUBLE_EQ(s.skin().stiffness_n_per_m(), 500);
  s.mutable_controller()->set_integral_gain_m_per_n(0.002);  // g = 1 at 500 N/m (stable), 4 at 2000 N/m
  ExpectIssue(s, "controller.integral_gain_m_per_n", "at skin k = 2000 N/m is unstable");
  // The proportional law with a converged IK: K_z (1 + C_z k) = 0.3 (1 + 1.5) = 0.75 at 500, 2.1 at 2000 N/m.
  s = LoadSystemConfig(kDefault);
  ASSERT_EQ(s.ik().mode(), CONVERGE);
  s.mutable_controller()->set_force_mode(PROPORTIONAL);
  s.mutable_controller()->set_k_t(2, 0.3);
  s.mutable_controller()->set_compliance_c_s(2, 3e-3);
  ExpectIssue(s, "controller.k_t[2]", "k = 2000 N/m is unstable");
  s.mutable_controller()->set_compliance_c_s(2, 3e-4);  // 0.48 at 2000 N/m: accepted
  EXPECT_NO_THROW(ValidateSystemOrThrow(s, "test"));
}

// The marker height must clear f_d / k at the bar's softest skin (200 N/m) too, not only at the configured k.
// The marker height is judged at the configured stiffness; the softest skin of the bar's range is a warning.
TEST(Config, MarkerHeightJudgedAtTheConfiguredSkinWarnedAtTheSoftest) {
  System s = LoadSystemConfig(kDefault);
  s.mutable_task()->set_f_d_n(0.8);  // 0.8 / 500 + 2 + 0.8 = 4.4 mm < 6 mm, but 0.8 / 200 + 2.8 = 6.8 mm > 6 mm
  EXPECT_NO_THROW(ValidateSystemOrThrow(s, "test"));
  const std::vector<std::string> warnings = SystemWarnings(s);
  ASSERT_EQ(warnings.size(), 1u);
  EXPECT_NE(warnings[0].find("landmarks.marker_height_m"), std::string::npos) << warnings[0];
  EXPECT_TRUE(SystemWarnings(LoadSystemConfig(kDefault)).empty());
  s.mutable_skin()->set_stiffness_n_per_m(250);  // 0.8 / 250 + 2.8 = 6.0 mm: refused at the configured k
  ExpectIssue(s, "landmarks.marker_height_m", "at the configured k = 250 N/m");
}

// max_force_offset_m: below marker height - sphere radius (the plate stays above the skin if contact is never
// seen), and at least approach_zone_m (the control library's requirement).
TEST(Config, MaxForceOffsetBounds) {
  System s = LoadSystemConfig(kDefault);
  EXPECT_DOUBLE_EQ(s.controller().max_force_offset_m(), 0.0048);
  s.mutable_controller()->set_max_force_offset_m(0.0055);  // 6 - 0.8 = 5.2 mm
  ExpectIssue(s, "controller.max_force_offset_m", "landmarks.sphere_radius_m = 0.0052 m");
  s.mutable_controller()->set_max_force_offset_m(0.0025);  // below the 3 mm approach zone
  ExpectIssue(s, "controller.max_force_offset_m", "controller.approach_zone_m = 0.003 m");
  EXPECT_DOUBLE_EQ(LoadSystemConfig(kParity).controller().max_force_offset_m(), 0.0048);
}

// The sim's force guard acts between f_d and f_max, with a horizon of at least one tick; occlusion windows
// (fault injection) name each landmark once and only landmarks 0..3.
TEST(Config, ForceGuardAndOcclusionBounds) {
  System s = LoadSystemConfig(kDefault);
  EXPECT_DOUBLE_EQ(s.sim().force_guard_n(), 2.5);
  EXPECT_EQ(s.sim().inject_occlusion_size(), 0);
  s.mutable_sim()->set_force_guard_n(3.2);  // above f_max = 3 N
  ExpectIssue(s, "sim.force_guard_n", "task.f_max_n = 3 N");
  s.mutable_sim()->set_force_guard_n(0.4);  // below f_d = 0.5 N: contact itself would be refused
  ExpectIssue(s, "sim.force_guard_n", "task.f_d_n = 0.5 N");
  s = LoadSystemConfig(kDefault);
  s.mutable_sim()->set_force_guard_horizon_s(0.02);  // shorter than the 33 ms tick
  ExpectIssue(s, "sim.force_guard_horizon_s", "at least one tick (0.033 s)");
  s = LoadSystemConfig(kDefault);
  auto* o = s.mutable_sim()->add_inject_occlusion();
  o->set_start_s(1.0);
  o->set_duration_s(0.5);
  o->add_landmark(2);
  EXPECT_NO_THROW(ValidateSystemOrThrow(s, "test"));
  o->add_landmark(2);
  ExpectIssue(s, "sim.inject_occlusion[0].landmark[1]", "listed twice");
  o->set_landmark(1, 4);
  ExpectIssue(s, "sim.inject_occlusion[0].landmark[1]", "");
}

TEST(Config, QuadrilateralAsymmetry) {
  using V = Eigen::Vector3d;
  EXPECT_LT(QuadrilateralAsymmetry({V(0, 0, 0), V(1, 0, 0), V(1.5, 1, 0), V(0.5, 1, 0)}), 1e-12);  // parallelogram
  EXPECT_LT(QuadrilateralAsymmetry({V(0, 0, 0), V(1, 1, 0), V(0, 3, 0), V(-1, 1, 0)}) , 1e-12);  // kite
  EXPECT_GT(QuadrilateralAsymmetry(CornerPoints(LoadSystemConfig(kDefault).landmarks())), 2e-3);
}

// ----- the default scene against the facts of docs/METHOD.md §Facts (a small DH chain here, independent of the
// kinematics library) -----------------------------------------------------------------------------------

Eigen::Isometry3d DhChain(const google::protobuf::RepeatedPtrField<DhJoint>& joints, const std::vector<double>& q) {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  for (int i = 0; i < joints.size(); ++i) {
    const DhJoint& j = joints[i];
    const double theta = j.type() == REVOLUTE ? q[i] + j.offset() : 0.0;
    const double d = j.type() == PRISMATIC ? j.d_m() + q[i] + j.offset() : j.d_m();
    X = X * Eigen::AngleAxisd(j.alpha_rad(), Eigen::Vector3d::UnitX()) * Eigen::Translation3d(j.a_m(), 0, 0) *
        Eigen::AngleAxisd(theta, Eigen::Vector3d::UnitZ()) * Eigen::Translation3d(0, 0, d);
  }
  return X;
}

TEST(DefaultScene, PsmTableReproducesTheCheckPointsOfTheMethod) {
  const System s = LoadSystemConfig(kDefault);
  const Eigen::Isometry3d X_6T = ToIsometry(s.psm().x_6t());
  const Eigen::Isometry3d A = DhChain(s.psm().joints(), {0, 0, 0.12, 0, 0, 0}) * X_6T;
  EXPECT_LT((A.translation() - Eigen::Vector3d(0, 0, -0.1237)).norm(), 1e-9);
  Eigen::Matrix3d R;
  R << 0, 1, 0, 1, 0, 0, 0, 0, -1;
  EXPECT_LT((A.linear() - R).norm(), 1e-9);
  const Eigen::Isometry3d B = DhChain(s.psm().joints(), {0.2, -0.1, 0.12, 0, 0, 0}) * X_6T;
  EXPECT_LT((B.translation() - Eigen::Vector3d(0.02445, 0.01235, -0.12063)).norm(), 1e-5);
}

TEST(DefaultScene, CameraSeesEverySpotAndTheHomeQuartet) {
  const System s = LoadSystemConfig(kDefault);
  std::vector<double> qe(s.ecm().joint_positions().begin(), s.ecm().joint_positions().end());
  const Eigen::Isometry3d X_WC = ToIsometry(s.ecm().x_we()) * DhChain(s.ecm().joints(), qe) * ToIsometry(s.ecm().x_kc());
  const Eigen::Isometry3d X_CW = X_WC.inverse();
  const Camera& cam = s.camera();
  const double margin_px = 20;
  auto expect_in_image = [&](const Eigen::Vector3d& p_W, const std::string& what) {
    const Eigen::Vector3d p = X_CW * p_W;
    ASSERT_GT(p.z(), 0.05) << what;
    ASSERT_LT(p.z(), 0.15) << what;  // working distance 0.05-0.15 m (docs/METHOD.md §Facts)
    const double u = cam.cx_px() + cam.fx_px() * p.x() / p.z(), v = cam.cy_px() + cam.fy_px() * p.y() / p.z();
    EXPECT_GT(u, margin_px) << what;
    EXPECT_LT(u, cam.width_px() - margin_px) << what;
    EXPECT_GT(v, margin_px) << what;
    EXPECT_LT(v, cam.height_px() - margin_px) << what;
  };
  // The optical axis passes through the middle spot (within 10 px).
  const auto spots = SpotFrames(s.spots(), s.skin());
  const Eigen::Vector3d mid = X_CW * spots[2].translation();
  EXPECT_LT(std::hypot(cam.fx_px() * mid.x() / mid.z(), cam.fy_px() * mid.y() / mid.z()), 10);
  // Skin quartets and the end-effector quartet at touchdown, plus a 2 mm lift for a height error.
  const Landmarks& lm = s.landmarks();
  for (size_t i = 0; i < spots.size(); ++i) {
    for (const auto& c : CornerPoints(lm)) {
      expect_in_image(spots[i] * c, "skin quartet of spot " + std::to_string(i));
      expect_in_image(spots[i] * (c - Eigen::Vector3d(0, 0, lm.marker_height_m() + 0.002)),
                      "end-effector quartet at spot " + std::to_string(i));
    }
  }
  // Home: the tip 30 mm above the middle spot, tool vertical, its quartet in view.
  std::vector<double> qh(s.home().joint_positions().q().begin(), s.home().joint_positions().q().end());
  const Eigen::Isometry3d X_WT = ToIsometry(s.psm().x_wr()) * DhChain(s.psm().joints(), qh) * ToIsometry(s.psm().x_6t());
  EXPECT_LT((X_WT.translation() - Eigen::Vector3d(0, 0, 0.03)).norm(), 1e-4);
  EXPECT_LT((X_WT.linear().col(2) - Eigen::Vector3d(0, 0, -1)).norm(), 1e-9);
  for (const auto& c : CornerPoints(lm)) {
    expect_in_image(X_WT * (c - Eigen::Vector3d(0, 0, lm.marker_height_m())), "end-effector quartet at home");
  }
  // At touchdown on a spot the tool frame equals the spot frame; at home (q4 = 0) the tool's x and y
  // already match the spot frames' (no roll needed).
  EXPECT_LT((X_WT.linear() - spots[2].linear()).norm(), 1e-9);
}

TEST(DefaultScene, SpotsNeedWorkingInsertion) {
  // Closed form of docs/METHOD.md §Facts for the first three joints: the wrist point is r = q3 - 0.0156 m from the
  // RCM, the tip 0.0193 m further along the shaft when the wrist is straight. With the tip vertical on a spot, the
  // wrist point lies about 0.0193 m above it; a coarse check until the kinematics library's IK confirms it.
  const System s = LoadSystemConfig(kDefault);
  const Eigen::Vector3d rcm = ToIsometry(s.psm().x_wr()).translation();
  for (const auto& X_WS : SpotFrames(s.spots(), s.skin())) {
    const Eigen::Vector3d wrist = X_WS.translation() + Eigen::Vector3d(0, 0, 0.0193);
    const double q3 = (wrist - rcm).norm() + 0.0156;
    EXPECT_GT(q3, s.psm().working_insertion_min_m() + 0.05);
    EXPECT_LT(q3, s.psm().joints(2).upper() - 0.05);
    const double tilt = std::acos((rcm - wrist).normalized().z());
    EXPECT_LT(tilt, s.psm().joints(4).upper() / 2);  // the wrist bends back by the shaft tilt
  }
}

}  // namespace
}  // namespace hfv::config
