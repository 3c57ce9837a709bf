// libFuzzer target "mcap": the MCAP reader (mcap::ReadStream, what mcap::ReadFile runs on an open file, as
// hfv-report, hfv-replay and the tests read recordings) on truncated and corrupted files.
//
// Input: byte 0 holds flags, the rest is the file. Flag 1: ReadOptions::allow_truncated. Flag 2: skip the
// CRC checks (validate_crcs = false), so that mutations inside chunks reach the record parsing. Properties
// checked:
// - the reader returns or throws McapError, nothing else (no overread, no allocation beyond the file);
// - every delivered message is on a channel that was read, the counts agree with what was delivered;
// - a file that reads as complete has no truncation note; a truncated one is reported only with
//   allow_truncated.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <map>
#include <string>
#include <vector>

#include "fuzz_check.hpp"
#include "mcap/mcap.hpp"

namespace mcap = hfv::mcap;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  mcap::ReadOptions options;
  options.allow_truncated = (data[0] & 1) != 0;
  options.validate_crcs = (data[0] & 2) == 0;
  std::vector<char> file(data + 1, data + size);
  file.push_back('\0');  // fmemopen needs a non-empty buffer; the stream is limited to the file's bytes
  std::FILE* stream = fmemopen(file.data(), file.size() - 1, "rb");
  HFV_FUZZ_CHECK(stream != nullptr);

  uint64_t delivered = 0;
  std::map<uint16_t, uint64_t> per_channel;
  mcap::ReadSummary summary;
  bool threw = false;
  try {
    summary = mcap::ReadStream(stream, "fuzz.mcap", options, [&](const mcap::Message& m, const mcap::Channel& c) {
      HFV_FUZZ_CHECK(m.channel_id == c.id);
      delivered++;
      per_channel[m.channel_id]++;
    });
  } catch (const mcap::McapError& e) {
    threw = true;
    HFV_FUZZ_CHECK(std::string(e.what()).find("fuzz.mcap") != std::string::npos);
  }
  std::fclose(stream);
  if (threw) return 0;
  HFV_FUZZ_CHECK(summary.messages == delivered);
  HFV_FUZZ_CHECK(summary.messages_per_channel == per_channel);
  for (const auto& [id, n] : per_channel) HFV_FUZZ_CHECK(summary.channels.count(id) == 1 && n > 0);
  HFV_FUZZ_CHECK(summary.complete == summary.truncation.empty());
  if (!summary.complete) HFV_FUZZ_CHECK(options.allow_truncated);
  return 0;
}
