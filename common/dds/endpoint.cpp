#include "dds/endpoint.hpp"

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
