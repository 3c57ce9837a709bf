// libFuzzer target "config": the system config loader as `hfv-config check FILE` and every service run it
// (config::ParseSystemConfig: protobuf text format, the schema rules of hfv/config/options.proto, CheckSystem,
// the issues' field paths and line numbers).
//
// Input: the text of a config file. Properties checked:
// - the loader returns a config or throws ConfigError, nothing else (any other exception is a crash here);
// - a ConfigError names the file and carries at least one issue with a message, and what() lists them;
// - an accepted config prints (config::ToText, what hfv-config merge writes) to text that loads again into an
//   equal config, and the conversions the services apply to a valid config (poses, spot frames, landmark
//   corners) give finite values.
#include <google/protobuf/util/message_differencer.h>

#include <cstddef>
#include <cstdint>
#include <string>

#include "config/config.hpp"
#include "config/system_config.hpp"
#include "fuzz_check.hpp"

namespace {

namespace config = hfv::config;

void CheckAccepted(const config::System& system) {
  const config::System again = config::ParseSystemConfig(config::ToText(system), "printed.pbtxt");
  HFV_FUZZ_CHECK(google::protobuf::util::MessageDifferencer::Equals(system, again));
  HFV_FUZZ_CHECK(config::ToIsometry(system.psm().x_wr()).matrix().allFinite());
  HFV_FUZZ_CHECK(config::ToIsometry(system.ecm().x_kc()).matrix().allFinite());
  for (const auto& X_WS : config::SpotFrames(system.spots(), system.skin())) HFV_FUZZ_CHECK(X_WS.matrix().allFinite());
  for (const auto& p : config::CornerPoints(system.landmarks())) HFV_FUZZ_CHECK(p.allFinite());
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  config::System system;
  try {
    system = config::ParseSystemConfig(text, "fuzz.pbtxt");
  } catch (const config::ConfigError& e) {
    HFV_FUZZ_CHECK(e.File() == "fuzz.pbtxt");
    HFV_FUZZ_CHECK(!e.Issues().empty());
    for (const config::Issue& issue : e.Issues()) {
      HFV_FUZZ_CHECK(!issue.message.empty());
      HFV_FUZZ_CHECK(issue.line >= 0 && issue.column >= 0);
    }
    HFV_FUZZ_CHECK(std::string(e.what()).rfind("fuzz.pbtxt", 0) == 0);
    return 0;
  }
  CheckAccepted(system);
  return 0;
}
