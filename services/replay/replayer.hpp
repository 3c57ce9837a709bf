// hfv-replay: publishes an MCAP recording of hfv-record back onto DDS.
//
//   hfv-replay --in FILE.mcap [--domain N] [--clock lockstep|realtime] [--profiles FILE]
//              [--rate X | --as-fast-as-possible] [--topics a,b,...] [--wait-match S]
//
// Writes: every recorded channel whose topic and schema are hfv wire types (or --topics), with the topic's QoS
//         class in the clock mode (default: the recording's, from its "hfv.recording" metadata). Each payload
//         is published as recorded: header, tick, stamp and seq unchanged.
// Pace:   a message goes out when (publish_time - first publish_time) / rate has passed since the first one
//         (rate 1: the recorded pace; publish_time is the message's header.stamp_ns, so lockstep recordings
//         replay at sim time); --as-fast-as-possible does not wait. A jump of more than 10 s between
//         consecutive publish times is not waited for (counted as re-based).
// Start:  waits up to --wait-match seconds (default 2) until every writer has matched a reader, so the first
//         messages are not published into the void.
// A truncated recording (a crashed recorder) is replayed up to its last complete chunk, with a warning.
// Exit codes: 0 done (or stopped by SIGINT/SIGTERM), 1 bad or unreadable file, 2 bad command line.
#pragma once

#include <string>
#include <vector>

namespace hfv::replay {

struct ReplayOptions {
  std::string in_path;
  int domain_id = 0;
  std::string clock_mode;     ///< "": the recording's
  std::string profiles_file;  ///< "": the default profiles
  std::string rig;            ///< "": no rig (the default partition)
  std::string security;       ///< --security (dds::ResolveSecurityDir); identity hfv-replay, whose permissions
                              ///< let it publish only into rigs whose id starts with "replay"
  double rate = 1.0;
  bool as_fast_as_possible = false;
  std::vector<std::string> topics;  ///< empty: every recorded hfv topic
  double wait_match_s = 2.0;
};

int RunReplay(const ReplayOptions& options);

/// The command line of hfv-replay (the flags above; --help or -h prints the usage): the options, then the stop
/// handlers and RunReplay. Returns the exit code.
int Main(int argc, char** argv);

}  // namespace hfv::replay
