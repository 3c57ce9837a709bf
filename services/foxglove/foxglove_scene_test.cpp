// Foxglove encodings: base64 against RFC 4648's vectors, a RawImage frame pixel for pixel, the schema texts as
// JSON, and the scene of the default config: the arm ends at the FK tip, the spheres take their status colours,
// the force arrow points along the force in W, every frame transform is there; the layout file names only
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
  const json tf = builder_.Transforms(0, {0, 0, 0.1163, 0, 0, 0, 0});
  std::set<std::string> children;
  for (const auto& t : tf.at("transforms")) children.insert(t.at("child_frame_id").get<std::string>());
  EXPECT_TRUE(children.count("R") && children.count("C") && children.count("T") && children.count("S1"));
  EXPECT_EQ(children.size(), 3 + builder_.SpotCount());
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
