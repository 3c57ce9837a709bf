// hfv-replay: publishes an MCAP recording back onto DDS (see replayer.hpp).
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <stdexcept>
#include <string>

#include "mcap/mcap.hpp"
#include "replay/replayer.hpp"
#include "service/service.hpp"

namespace {

const char* kUsage =
    "hfv-replay: publishes an hfv-record MCAP file back onto DDS\n"
    "usage: hfv-replay --in FILE.mcap [--domain N] [--clock lockstep|realtime] [--profiles FILE]\n"
    "                  [--rig ID] [--rate X | --as-fast-as-possible] [--topics a,b,...] [--wait-match S]\n"
    "                  [--security DIR|off]\n"
    "  --domain N             DDS domain (default 0)\n"
    "  --clock MODE           QoS profile set (default: the recording's clock mode)\n"
    "  --rig ID               publish into this rig's DDS partition (default: none)\n"
    "  --security DIR         DDS Security folder of deploy/pki (default $HFV_SECURITY, else runs/live/pki),\n"
    "                         or off; with it, only a rig whose id starts with 'replay' can be replayed into\n"
    "  --rate X               X times the recorded pace (publish-time deltas; default 1)\n"
    "  --as-fast-as-possible  no pacing\n"
    "  --topics a,b           only these topics\n"
    "  --wait-match S         wait up to S s for readers before publishing (default 2)\n"
    "Exit codes: 0 done, 1 bad file or failed writes, 2 bad command line.\n";

double Number(const std::string& flag, const std::string& v, double min) {
  char* end = nullptr;
  const double x = std::strtod(v.c_str(), &end);
  if (end == v.c_str() || *end != '\0' || !(x >= min)) {
    throw std::invalid_argument(flag + " '" + v + "': expected a number >= " + std::to_string(min));
  }
  return x;
}

}  // namespace

int main(int argc, char** argv) {
  hfv::replay::ReplayOptions o;
  try {
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      if (a == "--help" || a == "-h") {
        std::fputs(kUsage, stdout);
        return 0;
      }
      if (a == "--as-fast-as-possible") {
        o.as_fast_as_possible = true;
        continue;
      }
      if (i + 1 >= argc) throw std::invalid_argument(a + ": missing value (or unknown flag)");
      const std::string v = argv[++i];
      if (a == "--in") {
        o.in_path = v;
      } else if (a == "--domain") {
        o.domain_id = static_cast<int>(Number(a, v, 0));
      } else if (a == "--clock") {
        if (v != "lockstep" && v != "realtime") throw std::invalid_argument("--clock '" + v + "': lockstep or realtime");
        o.clock_mode = v;
      } else if (a == "--profiles") {
        o.profiles_file = v;
      } else if (a == "--security") {
        if (v.empty()) throw std::invalid_argument("--security '': a folder made by deploy/pki, or off");
        o.security = v;
      } else if (a == "--rig") {
        if (v.empty() || !hfv::dds::IsValidRigId(v)) throw std::invalid_argument("--rig '" + v + "': letters, digits, '_'");
        o.rig = v;
      } else if (a == "--rate") {
        o.rate = Number(a, v, 1e-6);
      } else if (a == "--topics") {
        std::stringstream ss(v);
        std::string t;
        while (std::getline(ss, t, ',')) {
          if (!t.empty()) o.topics.push_back(t);
        }
      } else if (a == "--wait-match") {
        o.wait_match_s = Number(a, v, 0);
      } else {
        throw std::invalid_argument("unknown flag '" + a + "'");
      }
    }
    if (o.in_path.empty()) throw std::invalid_argument("--in FILE.mcap is required");
  } catch (const std::exception& e) {
    std::fprintf(stderr, "hfv-replay: %s\n%s", e.what(), kUsage);
    return 2;
  }
  hfv::service::InstallStopHandlers();
  try {
    return hfv::replay::RunReplay(o);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "hfv-replay: %s\n", e.what());
    return 1;
  }
}
