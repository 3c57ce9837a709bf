// Foxglove encodings: base64 against RFC 4648's vectors, a RawImage frame pixel for pixel, the schema texts as
// JSON, and the scene of the default config: the arm ends at the FK tip, the spheres take their status colours,
// the force arrow points along the force in W, every frame transform is there, the endoscope and W -> E -> C
// follow the measured ECM pose; the layout file names only
// channels that hfv-foxglove serves.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <set>

#include "config/system_config.hpp"
#include "foxglove/foxglove_json.hpp"
#include "foxglove/scene.hpp"
#include "model/model.hpp"
#include "wire/wire.hpp"
#include <fstream>
#include <regex>

namespace {

namespace fox = hfv::foxglove;
using nlohmann::json;

TEST(FoxgloveJson, Base64OfTheRfcVectors) {
  const std::pair<const char*, const char*> cases[] = {{"", ""},         {"f", "Zg=="},         {"fo", "Zm8="},
                                                       {"foo", "Zm9v"},  {"foob", "Zm9vYg=="}, {"fooba", "Zm9vYmE="},
                                                       {"foobar", "Zm9vYmFy"}};
  for (const auto& [in, out] : cases) {
    EXPECT_EQ(fox::Base64(reinterpret_cast<const uint8_t*>(in), std::strlen(in)), out) << in;
  }
  const uint8_t high[] = {0xFF, 0xFE, 0x00};
  EXPECT_EQ(fox::Base64(high, 3), "//4A");
}

TEST(FoxgloveJson, SchemasAreJsonNamingTheirFields) {
  const json image = json::parse(fox::RawImageSchema());
  EXPECT_EQ(image.at("title"), "foxglove.RawImage");
  for (const char* f : {"timestamp", "frame_id", "width", "height", "encoding", "step", "data"}) {
    EXPECT_TRUE(image.at("properties").contains(f)) << f;
  }
  const json scene = json::parse(fox::SceneUpdateSchema());
  EXPECT_TRUE(scene.at("properties").at("entities").at("items").at("properties").contains("triangles"));
  const json tf = json::parse(fox::FrameTransformsSchema());
  EXPECT_TRUE(tf.at("properties").at("transforms").at("items").at("properties").contains("child_frame_id"));
  EXPECT_EQ(fox::SceneUpdateSchema().find('$'), std::string::npos);  // every placeholder filled
}

TEST(FoxgloveJson, RawImageCarriesThePixelsAndTheStamp) {
  auto image = std::make_unique<hfv::msg::CameraImage>();
  image->width(4);
  image->height(2);
  image->step(12);
  image->encoding(hfv::msg::ENCODING_RGB8);
  image->header().stamp_ns(3'000'000'123LL);
  for (size_t i = 0; i < 24; ++i) image->data()[i] = static_cast<uint8_t>(10 * i);
  const json j = json::parse(fox::RawImageJson(*image));
  EXPECT_EQ(j.at("timestamp").at("sec"), 3);
  EXPECT_EQ(j.at("timestamp").at("nsec"), 123);
  EXPECT_EQ(j.at("frame_id"), "C");
  EXPECT_EQ(j.at("width"), 4);
  EXPECT_EQ(j.at("height"), 2);
  EXPECT_EQ(j.at("step"), 12);
  EXPECT_EQ(j.at("encoding"), "rgb8");
  EXPECT_EQ(j.at("data"), fox::Base64(image->data().data(), 24));
  image->encoding(99);
  EXPECT_EQ(fox::RawImageJson(*image), "");  // unknown encoding
  image->encoding(hfv::msg::ENCODING_RGB8);
  image->step(2);
  EXPECT_EQ(fox::RawImageJson(*image), "");  // a row shorter than its pixels
}

class Scene : public ::testing::Test {
 protected:
  Scene() : system_(hfv::config::LoadSystemConfig("configs/default.pbtxt")), builder_(system_), model_(system_) {}
  hfv::config::System system_;
  fox::SceneBuilder builder_;
  hfv::model::Scene model_;
};

const json& EntityById(const json& update, const std::string& id) {
  for (const auto& e : update.at("entities")) {
    if (e.at("id") == id) return e;
  }
  static const json none;
  ADD_FAILURE() << "no entity " << id;
  return none;
}

hfv::frames::Vec3 Vec(const json& v) {
  return hfv::frames::Vec3(v.at("x").get<double>(), v.at("y").get<double>(), v.at("z").get<double>());
}

TEST_F(Scene, ArmEndsAtTheForwardKinematicsTip) {
  const std::vector<double> q = {0.2, -0.1, 0.12, 0.3, 0.1, -0.2, 0.0};
  Eigen::VectorXd qv(6);
  for (int i = 0; i < 6; ++i) qv[i] = q[static_cast<size_t>(i)];
  hfv::kinematics::ChainData data(model_.psm);
  ASSERT_EQ(hfv::kinematics::ForwardKinematics(model_.psm, qv, data), hfv::kinematics::KinematicsStatus::kOk);
  const hfv::frames::Vec3 tip_W = model_.X_WR * data.X_BT.translation();

  fox::SceneInputs in;
  in.q = q;
  const json update = builder_.LiveUpdate(5, in);
  const json& arm = EntityById(update, "arm");
  ASSERT_EQ(arm.at("cylinders").size(), 3u);
  const json& last = arm.at("lines").at(0).at("points");
  EXPECT_LT((Vec(last.back()) - tip_W).norm(), 1e-12);
  EXPECT_LT((Vec(last.front()) - model_.X_WR.translation()).norm(), 1e-12);
  // The distal cylinder's centre is half way between the wrist yaw axis and the tip, its length their distance.
  const json& distal = arm.at("cylinders").at(2);
  const hfv::frames::Vec3 yaw_W = model_.X_WR * data.X_BL[5].translation();
  EXPECT_LT((Vec(distal.at("pose").at("position")) - 0.5 * (yaw_W + tip_W)).norm(), 1e-12);
  EXPECT_NEAR(distal.at("size").at("z").get<double>(), (tip_W - yaw_W).norm(), 1e-12);
  // Not finite: no arm, no end-effector spheres.
  in.q[1] = std::nan("");
  const json broken = builder_.LiveUpdate(5, in);
  for (const auto& e : broken.at("entities")) EXPECT_NE(e.at("id"), "arm");
}

TEST_F(Scene, LandmarksTakeTheirStatusColours) {
  fox::SceneInputs in;
  in.q = {0, 0, 0.1163, 0, 0, 0, 0};
  const size_t spots = builder_.SpotCount();
  ASSERT_GE(spots, 3u);
  in.spot_status.assign(spots, hfv::msg::SPOT_PENDING);
  in.spot_status[0] = hfv::msg::SPOT_DONE;
  in.spot_status[1] = hfv::msg::SPOT_TARGET;
  const json update = builder_.LiveUpdate(0, in);
  const json& spheres = EntityById(update, "landmarks").at("spheres");
  ASSERT_EQ(spheres.size(), 4 * spots + 4);  // every skin quartet, then the end-effector quartet
  auto rgb = [&](size_t i) {
    const json& c = spheres.at(i).at("color");
    return std::array<int, 3>{static_cast<int>(std::lround(255 * c.at("r").get<double>())),
                              static_cast<int>(std::lround(255 * c.at("g").get<double>())),
                              static_cast<int>(std::lround(255 * c.at("b").get<double>()))};
  };
  const auto& colours = system_.landmarks().colours();
  auto expect = [](const hfv::config::Rgb& c) {
    return std::array<int, 3>{static_cast<int>(c.r()), static_cast<int>(c.g()), static_cast<int>(c.b())};
  };
  for (size_t k = 0; k < 4; ++k) {
    EXPECT_EQ(rgb(k), expect(colours.done()));
    EXPECT_EQ(rgb(4 + k), expect(colours.target()));
    EXPECT_EQ(rgb(8 + k), expect(colours.idle()));
    EXPECT_EQ(rgb(4 * spots + k), expect(colours.end_effector()));
    EXPECT_LT((Vec(spheres.at(4 + k).at("pose").at("position")) - builder_.SkinSpheres()[1][k]).norm(), 1e-12);
  }
}

TEST_F(Scene, ForceArrowPointsAlongTheForceInTheWorld) {
  fox::SceneInputs in;
  in.q = {0.1, 0.05, 0.12, 0.2, 0, 0, 0};
  in.have_force = true;
  in.force_S = hfv::frames::Vec3(0.1, 0.0, 0.5);
  hfv::frames::Pose X_WT;
  std::vector<hfv::frames::Vec3> points;
  ASSERT_TRUE(builder_.ArmPoints(in.q, &X_WT, &points));
  const json update = builder_.LiveUpdate(0, in);
  const json& arrows = EntityById(update, "force").at("arrows");
  ASSERT_EQ(arrows.size(), 1u);
  const json& o = arrows.at(0).at("pose").at("orientation");
  const Eigen::Quaterniond rot(o.at("w").get<double>(), o.at("x").get<double>(), o.at("y").get<double>(),
                               o.at("z").get<double>());
  const hfv::frames::Vec3 dir = rot * hfv::frames::Vec3::UnitX();
  EXPECT_LT((dir - (X_WT.linear() * in.force_S).normalized()).norm(), 1e-9);
  EXPECT_LT((Vec(arrows.at(0).at("pose").at("position")) - X_WT.translation()).norm(), 1e-12);
  const double length = arrows.at(0).at("shaft_length").get<double>() + arrows.at(0).at("head_length").get<double>();
  EXPECT_NEAR(length, 0.02 * in.force_S.norm(), 1e-12);
  in.force_S = hfv::frames::Vec3(0, 0, 0.001);  // below 0.02 N: the entity stays, empty
  EXPECT_TRUE(EntityById(builder_.LiveUpdate(0, in), "force").at("arrows").empty());
}

TEST_F(Scene, StaticSkinLiesOnTheSurfaceAndTransformsNameEveryFrame) {
  const json update = builder_.StaticUpdate(0);
  const json& tri = EntityById(update, "skin").at("triangles").at(0);
  EXPECT_EQ(tri.at("points").size(), 41u * 41u);
  EXPECT_EQ(tri.at("indices").size(), 40u * 40u * 6u);
  for (const auto& p : tri.at("points")) {
    const auto sp = model_.truth.surface.Above(p.at("x").get<double>(), p.at("y").get<double>());
    ASSERT_TRUE(sp.ok);
    EXPECT_NEAR(p.at("z").get<double>(), sp.point_W.z(), 1e-12);
  }
  fox::SceneInputs in;
  in.q = {0, 0, 0.1163, 0, 0, 0, 0};
  const json tf = builder_.Transforms(0, in);
  std::set<std::string> children;
  for (const auto& t : tf.at("transforms")) children.insert(t.at("child_frame_id").get<std::string>());
  EXPECT_TRUE(children.count("R") && children.count("E") && children.count("C") && children.count("T") &&
              children.count("S1"));
  EXPECT_EQ(children.size(), 4 + builder_.SpotCount());
}

hfv::frames::Pose TransformOf(const json& tf, const std::string& child, std::string* parent) {
  for (const auto& t : tf.at("transforms")) {
    if (t.at("child_frame_id") != child) continue;
    *parent = t.at("parent_frame_id").get<std::string>();
    const json& r = t.at("rotation");
    hfv::frames::Pose X = hfv::frames::Pose::Identity();
    X.linear() = Eigen::Quaterniond(r.at("w").get<double>(), r.at("x").get<double>(), r.at("y").get<double>(),
                                    r.at("z").get<double>())
                     .toRotationMatrix();
    X.translation() = Vec(t.at("translation"));
    return X;
  }
  ADD_FAILURE() << "no transform to " << child;
  return hfv::frames::Pose::Identity();
}

// The endoscope and W -> E -> C follow ECM/measured_cp: an ECM moved away from its held joints puts the shaft's
// end, the frustum's apex and the E -> C transform at FK of the new joints; before any sample, the config's pose.
TEST_F(Scene, EndoscopeAndCameraFrameFollowTheMeasuredEcmPose) {
  fox::SceneInputs in;
  in.q = {0, 0, 0.1163, 0, 0, 0, 0};
  std::string parent;
  // No sample yet: the config's held camera, X_WE X_EC0 = the scene's X_WC.
  {
    const json tf = builder_.Transforms(0, in);
    const hfv::frames::Pose X_WE = TransformOf(tf, "E", &parent);
    EXPECT_EQ(parent, "W");
    const hfv::frames::Pose X_EC = TransformOf(tf, "C", &parent);
    EXPECT_EQ(parent, "E");
    EXPECT_LT(((X_WE * X_EC).matrix() - model_.X_WC.matrix()).cwiseAbs().maxCoeff(), 1e-12);
  }
  // The ECM moved: yaw +0.2 rad, pitch -0.1 rad, insertion +1 cm from its held joints.
  hfv::kinematics::JointVector q = model_.q_ecm;
  q[0] += 0.2;
  q[1] -= 0.1;
  q[2] += 0.01;
  hfv::kinematics::ChainData data(model_.ecm);
  ASSERT_EQ(hfv::kinematics::ForwardKinematics(model_.ecm, q, data), hfv::kinematics::KinematicsStatus::kOk);
  in.have_camera = true;
  in.X_EC = data.X_BT;
  const hfv::frames::Pose X_WC = model_.X_WE * in.X_EC;
  ASSERT_GT((X_WC.translation() - model_.X_WC.translation()).norm(), 0.01) << "the test moves the camera";
  const json tf = builder_.Transforms(0, in);
  const hfv::frames::Pose X_EC = TransformOf(tf, "C", &parent);
  EXPECT_LT((X_EC.matrix() - in.X_EC.matrix()).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT(((TransformOf(tf, "E", &parent) * X_EC).matrix() - X_WC.matrix()).cwiseAbs().maxCoeff(), 1e-12);

  const json update = builder_.LiveUpdate(0, in);
  const json& scope = EntityById(update, "endoscope");
  ASSERT_EQ(scope.at("cylinders").size(), 1u);
  // The shaft: on the line through the ECM's RCM (E's origin) and the camera, ending at the camera.
  const json& shaft = scope.at("cylinders").at(0);
  const json& o = shaft.at("pose").at("orientation");
  const hfv::frames::Vec3 axis = Eigen::Quaterniond(o.at("w").get<double>(), o.at("x").get<double>(),
                                                    o.at("y").get<double>(), o.at("z").get<double>()) *
                                 hfv::frames::Vec3::UnitZ();
  const hfv::frames::Vec3 centre = Vec(shaft.at("pose").at("position"));
  const double length = shaft.at("size").at("z").get<double>();
  const hfv::frames::Vec3 ends[2] = {centre - 0.5 * length * axis, centre + 0.5 * length * axis};
  EXPECT_LT(std::min((ends[0] - X_WC.translation()).norm(), (ends[1] - X_WC.translation()).norm()), 1e-12);
  const hfv::frames::Vec3 rcm = model_.X_WE.translation();
  EXPECT_LT((rcm - centre).cross(axis).norm(), 1e-12) << "the shaft passes through the ECM's RCM";
  // The frustum: 4 rays from the camera and the 4 edges of the image rectangle at kFrustumDepth_m along z_C,
  // whose corners project onto the image corners.
  const json& pts = scope.at("lines").at(0).at("points");
  ASSERT_EQ(pts.size(), 16u);
  const auto& k = model_.intrinsics;
  const double corner_u[4] = {0, double(k.width_px), double(k.width_px), 0};
  const double corner_v[4] = {0, 0, double(k.height_px), double(k.height_px)};
  for (size_t i = 0; i < 4; ++i) {
    EXPECT_LT((Vec(pts.at(4 * i)) - X_WC.translation()).norm(), 1e-12);
    const hfv::frames::Vec3 c_C = X_WC.inverse() * Vec(pts.at(4 * i + 1));
    EXPECT_NEAR(c_C.z(), fox::SceneBuilder::kFrustumDepth_m, 1e-12);
    EXPECT_NEAR(k.fx_px * c_C.x() / c_C.z() + k.cx_px, corner_u[i], 1e-9) << i;
    EXPECT_NEAR(k.fy_px * c_C.y() / c_C.z() + k.cy_px, corner_v[i], 1e-9) << i;
  }
  // A non-finite measured pose falls back to the config's.
  in.X_EC.translation().x() = std::nan("");
  EXPECT_LT((builder_.CameraInWorld(in).matrix() - model_.X_WC.matrix()).cwiseAbs().maxCoeff(), 1e-12);
}

TEST(FoxgloveLayout, EveryTopicItNamesIsServed) {
  std::ifstream f("configs/foxglove/hfv_layout.json");
  ASSERT_TRUE(f.good());
  const json layout = json::parse(f);
  std::set<std::string> served = {fox::kImageTopic, fox::kSceneTopic, fox::kTransformsTopic};
  for (const auto& t : hfv::wire::AllTopics()) served.insert(t.topic);
  std::set<std::string> named;
  const json& panels = layout.at("configById");
  named.insert(panels.at("Image!hfv").at("imageMode").at("imageTopic").get<std::string>());
  for (const auto& [topic, settings] : panels.at("3D!hfv").at("topics").items()) named.insert(topic);
  // Message paths quote the topic: "\"PSM1/body/measured_cf\".force_n[2]".
  const std::regex quoted("^\"([^\"]+)\"");
  auto add_path = [&](const std::string& path) {
    std::smatch m;
    ASSERT_TRUE(std::regex_search(path, m, quoted)) << path;
    named.insert(m[1]);
  };
  for (const char* plot : {"Plot!hfvforce", "Plot!hfvimage"}) {
    for (const auto& p : panels.at(plot).at("paths")) add_path(p.at("value").get<std::string>());
  }
  add_path(panels.at("RawMessages!hfvtask").at("topicPath").get<std::string>());
  EXPECT_GE(named.size(), 6u);
  for (const auto& t : named) EXPECT_EQ(served.count(t), 1u) << t << " is not a channel of hfv-foxglove";
  // Every panel in the layout tree has a configuration.
  std::function<void(const json&)> walk = [&](const json& node) {
    if (node.is_string()) {
      EXPECT_TRUE(panels.contains(node.get<std::string>())) << node;
    } else {
      walk(node.at("first"));
      walk(node.at("second"));
    }
  };
  walk(layout.at("layout"));
}

}  // namespace
