#include "foxglove/bridge.hpp"

#include <hfv/msg/hfvPubSubTypes.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cinttypes>
#include <cstdio>
#include <map>
#include <memory>
#include <stdexcept>
#include <websocketpp/config/asio_no_tls.hpp>
#include <websocketpp/server.hpp>

#include "dds/decode.hpp"
#include "dds/participant.hpp"
#include "foxglove/foxglove_json.hpp"
#include "foxglove/scene.hpp"
#include "mcap/omgidl.hpp"
#include "service/heartbeat.hpp"
#include "wire/wire.hpp"

namespace hfv::foxglove {

namespace {

namespace msg = hfv::msg;
namespace topics = hfv::dds::topics;
using nlohmann::json;
using Server = websocketpp::server<websocketpp::config::asio>;
using Hdl = websocketpp::connection_hdl;

constexpr const char* kSubprotocol = "foxglove.websocket.v1";
constexpr size_t kMaxBufferedBytes = size_t{32} << 20;  // per client: beyond it, messages are dropped
constexpr double kMaxRateHz = 30.0;

double ParseRate(const std::string& flag, const std::string& v) {
  char* end = nullptr;
  const double r = std::strtod(v.c_str(), &end);
  if (end == v.c_str() || *end != '\0' || !(r >= 0.0 && r <= kMaxRateHz)) {
    throw std::invalid_argument(flag + " '" + v + "': expected a rate in [0, 30] Hz");
  }
  return r;
}

int64_t SteadyNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

void PutLe(std::string& out, uint64_t v, int n) {
  for (int i = 0; i < n; ++i) out.push_back(static_cast<char>((v >> (8 * i)) & 0xFF));
}

struct Channel {
  uint32_t id = 0;
  std::string topic, encoding, schema_name, schema_encoding, schema;
  std::atomic<int> subscribers{0};
  uint64_t sent = 0, dropped = 0;
};

struct Client {
  std::map<uint32_t, uint32_t> channel_of;       // subscription id -> channel id
  std::map<uint32_t, uint32_t> subscription_of;  // channel id -> subscription id
  std::string name;
};

/// One rate limit on wall-clock time, readable from any thread.
class RateGate {
 public:
  explicit RateGate(double hz) { Set(hz); }
  void Set(double hz) { hz_.store(hz); }
  double Hz() const { return hz_.load(); }
  /// True (and the gate closes for 1/hz) when the last pass is at least 1/hz ago.
  bool Pass() {
    const double hz = hz_.load();
    if (!(hz > 0.0)) return false;
    const int64_t now = SteadyNs();
    int64_t last = last_.load();
    if (last != 0 && static_cast<double>(now - last) < 1e9 / hz) return false;
    return last_.compare_exchange_strong(last, now);
  }

 private:
  std::atomic<double> hz_{0.0};
  std::atomic<int64_t> last_{0};
};

class Bridge {
 public:
  Bridge(const service::Startup& startup, const BridgeOptions& options)
      : startup_(startup), options_(options), scene_(startup.config), image_gate_(options.image_rate_hz),
        scene_gate_(options.scene_rate_hz) {
    const mcap::IdlModel idl(wire::WireIdl());
    for (const auto& spec : wire::AllTopics()) {
      auto c = std::make_unique<Channel>();
      c->id = static_cast<uint32_t>(channels_.size() + 1);
      c->topic = spec.topic;
      c->encoding = "cdr";
      c->schema_name = spec.type_name;
      c->schema_encoding = "omgidl";
      c->schema = idl.SchemaFor(spec.type_name);
      channels_.push_back(std::move(c));
    }
    auto add_json = [&](const char* topic, const char* name, const std::string& schema) {
      auto c = std::make_unique<Channel>();
      c->id = static_cast<uint32_t>(channels_.size() + 1);
      c->topic = topic;
      c->encoding = "json";
      c->schema_name = name;
      c->schema_encoding = "jsonschema";
      c->schema = schema;
      channels_.push_back(std::move(c));
      return channels_.back().get();
    };
    image_channel_ = add_json(kImageTopic, kRawImageSchemaName, RawImageSchema());
    scene_channel_ = add_json(kSceneTopic, kSceneUpdateSchemaName, SceneUpdateSchema());
    tf_channel_ = add_json(kTransformsTopic, kFrameTransformsSchemaName, FrameTransformsSchema());

    server_.clear_access_channels(websocketpp::log::alevel::all);
    server_.clear_error_channels(websocketpp::log::elevel::all);
    server_.set_error_channels(websocketpp::log::elevel::fatal);
    server_.init_asio(&ioc_);
    server_.set_reuse_addr(true);
    server_.set_validate_handler([this](Hdl h) { return Validate(h); });
    server_.set_open_handler([this](Hdl h) { OnOpen(h); });
    server_.set_close_handler([this](Hdl h) { OnClose(h); });
    server_.set_fail_handler([this](Hdl h) { OnClose(h); });
    server_.set_message_handler([this](Hdl h, Server::message_ptr m) { OnMessage(h, m); });
  }

  int Run() {
    asio::error_code ec;
    const asio::ip::address address = asio::ip::make_address(options_.address, ec);
    if (ec) {
      std::fprintf(stderr, "hfv-foxglove: --address '%s': %s\n", options_.address.c_str(), ec.message().c_str());
      return 1;
    }
    server_.listen(asio::ip::tcp::endpoint(address, static_cast<unsigned short>(options_.port)), ec);
    if (ec) {
      std::fprintf(stderr, "hfv-foxglove: cannot listen on %s:%d: %s\n", options_.address.c_str(), options_.port,
                   ec.message().c_str());
      return 1;
    }
    server_.start_accept(ec);
    if (ec) {
      std::fprintf(stderr, "hfv-foxglove: cannot accept on %s:%d: %s\n", options_.address.c_str(), options_.port,
                   ec.message().c_str());
      return 1;
    }

    dds::Participant participant(service::ParticipantOptionsFor(startup_, "hfv-foxglove"));
    const auto& specs = wire::AllTopics();
    for (size_t i = 0; i < specs.size(); ++i) {
      const std::string& topic = specs[i].topic;
      const bool image = topic == topics::kImage;
      const bool scene_input = topic == topics::kMeasuredJs || topic == topics::kLandmarkColours ||
                               topic == topics::kMeasuredCf || topic == topics::kEcmMeasuredCp;
      const bool clock = topic == topics::kClock;
      wire::TickFilter filter;
      if (image) {
        // Serialising a frame costs 0.9 MB of copying: only frames someone will see, at the chosen rate.
        image_tap_ = i;
        filter = [this](uint64_t) {
          const bool wanted = channels_[image_tap_]->subscribers.load() > 0 || image_channel_->subscribers.load() > 0;
          return wanted && image_gate_.Pass();
        };
      } else {
        // Nothing is copied or queued for a topic that no client needs: the bridge costs the run little while
        // nobody watches (the clock feeds every client's time frames, four topics feed the scene).
        Channel* channel = channels_[i].get();
        filter = [this, channel, scene_input, clock](uint64_t) {
          return channel->subscribers.load() > 0 || (clock && open_clients_.load() > 0) ||
                 (scene_input && (scene_channel_->subscribers.load() > 0 || tf_channel_->subscribers.load() > 0));
        };
      }
      taps_.push_back(wire::MakeTap(
          participant, specs[i], i, image ? 2 : 256,
          [this](wire::RawSample&& s) {
            asio::post(ioc_, [this, sample = std::move(s)]() { OnSample(sample); });
          },
          filter));
    }
    std::fprintf(stderr, "hfv-foxglove: listening on ws://%s:%d (%s), %zu channels, %s clock, domain %d\n",
                 options_.address.c_str(), options_.port, kSubprotocol, channels_.size(),
                 startup_.clock_mode.c_str(), startup_.domain_id);

    // The heartbeat "foxglove": in lockstep STARTING until the loop's streams have matched writers here, then ACTIVE,
    // so that a sim told to await "foxglove" starts once nothing of tick 0 would be lost to the clients.
    service::HeartbeatPublisher heartbeat(participant, "foxglove");
    bool active = startup_.clock_mode != "lockstep";
    heartbeat.Publish(0, 0, active ? msg::SERVICE_ACTIVE : msg::SERVICE_STARTING, active ? 0 : msg::HOLD_STARTUP, 0,
                      0, 0, 0);
    asio::steady_timer timer(ioc_);
    std::function<void(const asio::error_code&)> tick = [&](const asio::error_code&) {
      if (service::StopRequested()) {
        Shutdown();
        return;
      }
      if (!active && wire::MissingLoopWriters(taps_).empty()) {
        active = true;
        std::fprintf(stderr, "hfv-foxglove: every stream of the loop has a writer: ACTIVE\n");
        heartbeat.Publish(0, 0, msg::SERVICE_ACTIVE, 0, 0, 0, 0, 0);
      }
      timer.expires_after(std::chrono::milliseconds(50));
      timer.async_wait(tick);
    };
    timer.expires_after(std::chrono::milliseconds(50));
    timer.async_wait(tick);
    ioc_.run();
    taps_.clear();

    std::printf("hfv-foxglove: %" PRIu64 " connections; per channel: messages sent, dropped (slow client)\n",
                connections_);
    for (const auto& c : channels_) {
      if (c->sent + c->dropped == 0) continue;
      std::printf("%-24s %-28s %10" PRIu64 " %8" PRIu64 "\n", c->topic.c_str(), c->schema_name.c_str(), c->sent,
                  c->dropped);
    }
    std::printf("%-24s %-28s %10" PRIu64 "\n", "(time)", "-", time_sent_);
    std::fflush(stdout);
    return 0;
  }

 private:
  // ----- connections (all on the io thread) -----

  bool Validate(Hdl h) {
    auto con = server_.get_con_from_hdl(h);
    for (const std::string& p : con->get_requested_subprotocols()) {
      if (p == kSubprotocol) {
        con->select_subprotocol(kSubprotocol);
        return true;
      }
    }
    std::fprintf(stderr, "hfv-foxglove: refused a client without the %s subprotocol\n", kSubprotocol);
    return false;
  }

  void OnOpen(Hdl h) {
    if (stopping_) return;
    auto con = server_.get_con_from_hdl(h);
    Client& c = clients_[h];
    c.name = con->get_remote_endpoint();
    ++connections_;
    open_clients_++;
    json info;
    info["op"] = "serverInfo";
    info["name"] = "hfv-foxglove";
    info["capabilities"] = json::array({"time", "parameters"});
    info["supportedEncodings"] = json::array();
    info["metadata"] = {{"clock_mode", startup_.clock_mode},
                        {"domain_id", std::to_string(startup_.domain_id)},
                        {"config", startup_.options.config_path},
                        {"image_topic", kImageTopic},
                        {"scene_topic", kSceneTopic},
                        {"transforms_topic", kTransformsTopic}};
    info["sessionId"] = std::to_string(session_id_);
    SendText(h, info.dump());
    json adv;
    adv["op"] = "advertise";
    adv["channels"] = json::array();
    for (const auto& ch : channels_) {
      adv["channels"].push_back({{"id", ch->id},
                                 {"topic", ch->topic},
                                 {"encoding", ch->encoding},
                                 {"schemaName", ch->schema_name},
                                 {"schemaEncoding", ch->schema_encoding},
                                 {"schema", ch->schema}});
    }
    SendText(h, adv.dump());
    std::fprintf(stderr, "hfv-foxglove: client %s connected\n", c.name.c_str());
  }

  void OnClose(Hdl h) {
    auto it = clients_.find(h);
    if (it == clients_.end()) return;
    for (const auto& [sub, channel] : it->second.channel_of) channels_[channel - 1]->subscribers--;
    open_clients_--;
    std::fprintf(stderr, "hfv-foxglove: client %s left\n", it->second.name.c_str());
    clients_.erase(it);
  }

  void Status(Hdl h, int level, const std::string& message) {
    SendText(h, json{{"op", "status"}, {"level", level}, {"message", message}}.dump());
  }

  json ParameterList(const std::vector<std::string>& names) const {
    json list = json::array();
    for (const std::string& n : names) {
      if (n == "image_rate_hz") list.push_back({{"name", n}, {"value", image_gate_.Hz()}, {"type", "float64"}});
      if (n == "scene_rate_hz") list.push_back({{"name", n}, {"value", scene_gate_.Hz()}, {"type", "float64"}});
    }
    return list;
  }

  void OnMessage(Hdl h, Server::message_ptr m) {
    auto it = clients_.find(h);
    if (it == clients_.end()) return;
    Client& client = it->second;
    if (m->get_opcode() != websocketpp::frame::opcode::text) {
      Status(h, 2, "binary messages from clients are not supported (no clientPublish, no services)");
      return;
    }
    json j;
    try {
      j = json::parse(m->get_payload());
    } catch (const std::exception& e) {
      Status(h, 2, std::string("not JSON: ") + e.what());
      return;
    }
    const std::string op = j.value("op", "");
    try {
      if (op == "subscribe") {
        for (const auto& s : j.at("subscriptions")) {
          const uint32_t id = s.at("id").get<uint32_t>();
          const uint32_t channel = s.at("channelId").get<uint32_t>();
          if (channel == 0 || channel > channels_.size()) {
            Status(h, 1, "subscribe: no channel " + std::to_string(channel));
          } else if (client.channel_of.count(id) != 0) {
            Status(h, 1, "subscribe: subscription id " + std::to_string(id) + " is in use");
          } else if (client.subscription_of.count(channel) != 0) {
            Status(h, 1, "subscribe: channel " + std::to_string(channel) + " is already subscribed");
          } else {
            client.channel_of[id] = channel;
            client.subscription_of[channel] = id;
            channels_[channel - 1]->subscribers++;
            if (channels_[channel - 1].get() == scene_channel_) SendScene(&h, true);
          }
        }
      } else if (op == "unsubscribe") {
        for (const auto& s : j.at("subscriptionIds")) {
          const uint32_t id = s.get<uint32_t>();
          auto sub = client.channel_of.find(id);
          if (sub == client.channel_of.end()) {
            Status(h, 1, "unsubscribe: no subscription " + std::to_string(id));
            continue;
          }
          channels_[sub->second - 1]->subscribers--;
          client.subscription_of.erase(sub->second);
          client.channel_of.erase(sub);
        }
      } else if (op == "getParameters") {
        std::vector<std::string> names = j.value("parameterNames", std::vector<std::string>{});
        if (names.empty()) names = {"image_rate_hz", "scene_rate_hz"};
        json reply{{"op", "parameterValues"}, {"parameters", ParameterList(names)}};
        if (j.contains("id")) reply["id"] = j["id"];
        SendText(h, reply.dump());
      } else if (op == "setParameters") {
        std::vector<std::string> names;
        for (const auto& p : j.at("parameters")) {
          const std::string name = p.at("name").get<std::string>();
          const double v = p.at("value").get<double>();
          if (!(v >= 0.0 && v <= kMaxRateHz) || (name != "image_rate_hz" && name != "scene_rate_hz")) {
            Status(h, 1, "setParameters: " + name + " = " + p.at("value").dump() +
                             ": expected image_rate_hz or scene_rate_hz in [0, 30]");
            continue;
          }
          (name == "image_rate_hz" ? image_gate_ : scene_gate_).Set(v);
          names.push_back(name);
          std::fprintf(stderr, "hfv-foxglove: %s set to %g by %s\n", name.c_str(), v, client.name.c_str());
        }
        json reply{{"op", "parameterValues"}, {"parameters", ParameterList(names)}};
        if (j.contains("id")) reply["id"] = j["id"];
        SendText(h, reply.dump());
      } else {
        Status(h, 1, "unsupported op '" + op + "'");
      }
    } catch (const std::exception& e) {
      Status(h, 2, op + ": malformed request: " + e.what());
    }
  }

  void Shutdown() {
    if (stopping_) return;
    stopping_ = true;
    asio::error_code ec;
    server_.stop_listening(ec);
    for (auto& [h, c] : clients_) server_.close(h, websocketpp::close::status::going_away, "hfv-foxglove stops", ec);
    // Let the close handshakes go out, then end the loop.
    auto timer = std::make_shared<asio::steady_timer>(ioc_, std::chrono::milliseconds(300));
    timer->async_wait([this, timer](const asio::error_code&) { ioc_.stop(); });
  }

  // ----- sending (io thread) -----

  bool SendText(Hdl h, const std::string& text) {
    asio::error_code ec;
    server_.send(h, text, websocketpp::frame::opcode::text, ec);
    return !ec;
  }

  /// A Message Data frame of `channel` to every subscriber (or only to `only`).
  void Publish(Channel* channel, int64_t stamp_ns, const uint8_t* data, size_t size, const Hdl* only = nullptr) {
    if (channel->subscribers.load() <= 0 && only == nullptr) return;
    std::string frame;
    frame.reserve(1 + 4 + 8 + size);
    frame.push_back(1);
    PutLe(frame, 0, 4);  // subscription id, per client below
    PutLe(frame, static_cast<uint64_t>(std::max<int64_t>(0, stamp_ns)), 8);
    frame.append(reinterpret_cast<const char*>(data), size);
    for (auto& [h, client] : clients_) {
      if (only != nullptr && (only->owner_before(h) || h.owner_before(*only))) continue;
      auto sub = client.subscription_of.find(channel->id);
      if (sub == client.subscription_of.end()) continue;
      for (int i = 0; i < 4; ++i) frame[static_cast<size_t>(1 + i)] = static_cast<char>((sub->second >> (8 * i)) & 0xFF);
      asio::error_code ec;
      auto con = server_.get_con_from_hdl(h, ec);
      if (ec || con->get_buffered_amount() > kMaxBufferedBytes) {
        channel->dropped++;
        continue;
      }
      server_.send(h, frame, websocketpp::frame::opcode::binary, ec);
      if (ec) {
        channel->dropped++;
      } else {
        channel->sent++;
      }
    }
  }

  void PublishJson(Channel* channel, int64_t stamp_ns, const json& j, const Hdl* only = nullptr) {
    const std::string text = j.dump();
    Publish(channel, stamp_ns, reinterpret_cast<const uint8_t*>(text.data()), text.size(), only);
  }

  void SendScene(const Hdl* only, bool with_static) {
    if (with_static) PublishJson(scene_channel_, last_stamp_ns_, scene_.StaticUpdate(last_stamp_ns_), only);
    PublishJson(scene_channel_, last_stamp_ns_, scene_.LiveUpdate(last_stamp_ns_, scene_inputs_), only);
  }

  void OnSample(const wire::RawSample& s) {
    if (stopping_) return;
    Channel* channel = channels_[s.tap_id].get();
    const std::string& topic = channel->topic;
    if (topic == topics::kClock) {
      last_stamp_ns_ = s.stamp_ns;
      std::string frame;
      frame.push_back(2);
      PutLe(frame, static_cast<uint64_t>(std::max<int64_t>(0, s.stamp_ns)), 8);
      for (auto& [h, client] : clients_) {
        asio::error_code ec;
        server_.send(h, frame, websocketpp::frame::opcode::binary, ec);
        if (!ec) ++time_sent_;
      }
    } else if (topic == topics::kMeasuredJs) {
      msg::JointState js;
      if (dds::DeserializeBytes<msg::JointStatePubSubType>(s.cdr.data(), s.cdr.size(), js)) {
        scene_inputs_.q.assign(js.position().begin(), js.position().end());
      }
    } else if (topic == topics::kLandmarkColours) {
      msg::LandmarkColours lc;
      if (dds::DeserializeBytes<msg::LandmarkColoursPubSubType>(s.cdr.data(), s.cdr.size(), lc)) {
        const uint32_t n = std::min<uint32_t>(lc.spot_count(), static_cast<uint32_t>(lc.spots().size()));
        scene_inputs_.spot_status.assign(lc.spots().begin(), lc.spots().begin() + n);
      }
    } else if (topic == topics::kMeasuredCf) {
      msg::FilteredWrench w;
      if (dds::DeserializeBytes<msg::FilteredWrenchPubSubType>(s.cdr.data(), s.cdr.size(), w)) {
        scene_inputs_.force_S = frames::Vec3(w.force_n()[0], w.force_n()[1], w.force_n()[2]);
        scene_inputs_.have_force = true;
      }
    } else if (topic == topics::kEcmMeasuredCp) {
      msg::CartesianPose cp;
      if (dds::DeserializeBytes<msg::CartesianPosePubSubType>(s.cdr.data(), s.cdr.size(), cp) && cp.valid()) {
        scene_inputs_.X_EC = frames::FromPositionQuaternion(cp.position_m().data(), cp.orientation_xyzw().data());
        scene_inputs_.have_camera = true;
      }
    }
    Publish(channel, s.stamp_ns, s.cdr.data(), s.cdr.size());
    if (topic == topics::kImage && image_channel_->subscribers.load() > 0) {
      if (!image_) image_ = std::make_unique<msg::CameraImage>();
      if (dds::DeserializeBytes<msg::CameraImagePubSubType>(s.cdr.data(), s.cdr.size(), *image_)) {
        const std::string text = RawImageJson(*image_);
        if (!text.empty()) {
          Publish(image_channel_, s.stamp_ns, reinterpret_cast<const uint8_t*>(text.data()), text.size());
        }
      }
    }
    if (topic == topics::kMeasuredJs && (scene_channel_->subscribers.load() > 0 || tf_channel_->subscribers.load() > 0) &&
        scene_gate_.Pass()) {
      last_stamp_ns_ = std::max(last_stamp_ns_, s.stamp_ns);
      SendScene(nullptr, false);
      PublishJson(tf_channel_, s.stamp_ns, scene_.Transforms(s.stamp_ns, scene_inputs_));
    }
  }

  const service::Startup& startup_;
  BridgeOptions options_;
  SceneBuilder scene_;
  asio::io_context ioc_;
  Server server_;
  std::vector<std::unique_ptr<Channel>> channels_;
  Channel* image_channel_ = nullptr;
  Channel* scene_channel_ = nullptr;
  Channel* tf_channel_ = nullptr;
  size_t image_tap_ = 0;
  std::map<Hdl, Client, std::owner_less<Hdl>> clients_;
  std::vector<std::unique_ptr<wire::Tap>> taps_;
  RateGate image_gate_, scene_gate_;
  bool stopping_ = false;
  uint64_t connections_ = 0, time_sent_ = 0;
  std::atomic<int> open_clients_{0};  // read by the taps' filters
  int64_t session_id_ = wire::WallNowNs();
  // The scene's live state.
  int64_t last_stamp_ns_ = 0;
  SceneInputs scene_inputs_;  // joints, landmark colours, force, camera: the last sample of each
  std::unique_ptr<msg::CameraImage> image_;
};

}  // namespace

BridgeOptions ParseBridgeOptions(const std::vector<std::string>& extra) {
  BridgeOptions o;
  for (size_t i = 0; i + 1 < extra.size(); i += 2) {
    const std::string& k = extra[i];
    const std::string& v = extra[i + 1];
    if (k == "--address") {
      asio::error_code ec;
      asio::ip::make_address(v, ec);
      if (ec) throw std::invalid_argument("--address '" + v + "': not an IP address");
      o.address = v;
    } else if (k == "--port") {
      char* end = nullptr;
      const long p = std::strtol(v.c_str(), &end, 10);
      if (end == v.c_str() || *end != '\0' || p < 1 || p > 65535) {
        throw std::invalid_argument("--port '" + v + "': expected 1..65535");
      }
      o.port = static_cast<int>(p);
    } else if (k == "--image-rate") {
      o.image_rate_hz = ParseRate(k, v);
    } else if (k == "--scene-rate") {
      o.scene_rate_hz = ParseRate(k, v);
    }
  }
  return o;
}

int RunBridge(const service::Startup& startup, const BridgeOptions& options) {
  Bridge bridge(startup, options);
  return bridge.Run();
}

}  // namespace hfv::foxglove
