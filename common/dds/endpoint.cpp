#include "dds/endpoint.hpp"

#include <cstdio>
#include <iostream>

namespace hfv::dds::detail {

bool WaitMatched(std::mutex& m, std::condition_variable& cv, const std::atomic<int>& matched, int count,
                 std::chrono::milliseconds timeout) {
  std::unique_lock<std::mutex> lock(m);
  return cv.wait_for(lock, timeout, [&] { return matched.load() >= count; });
}

void LogEvent(const std::string& topic, const std::string& what) {
  std::cerr << "[hfv-dds] " << topic << ": " << what << std::endl;
}

}  // namespace hfv::dds::detail

namespace hfv::dds {

std::string GuidText(const std::array<uint8_t, 16>& guid) {
  std::string out;
  char b[4];
  for (size_t i = 0; i < guid.size(); ++i) {
    std::snprintf(b, sizeof b, "%02x", guid[i]);
    out += b;
    if (i == 11) {
      out += '|';
    } else if (i % 4 == 3 && i + 1 < guid.size()) {
      out += '.';
    }
  }
  return out;
}

std::string WriterName(const std::array<uint8_t, 16>& guid) {
  const long announced = AnnouncedPid(guid);
  if (announced > 0) return "pid " + std::to_string(announced) + ", writer " + GuidText(guid);
  const long pid16 = GuidPid(guid);
  if (pid16 >= 0) return "pid16 " + std::to_string(pid16) + ", writer " + GuidText(guid);
  return "pid unknown, writer " + GuidText(guid);
}

long GuidPid(const std::array<uint8_t, 16>& guid) {
  if (guid[0] != 0x01 || guid[1] != 0x0f) return -1;  // not eProsima's vendor id: the layout is not known
  return static_cast<long>(static_cast<uint32_t>(guid[4]) | (static_cast<uint32_t>(guid[5]) << 8));
}

}  // namespace hfv::dds
