#include "service/heartbeat_monitor.hpp"

#include <hfv/msg/hfv.h>

#include <iomanip>
#include <sstream>
#include <stdexcept>

#include "enums/wire_enums.hpp"

namespace hfv::service {

const char* HoldReasonName(uint32_t reason) { return enums::HoldReasonName(reason); }

HeartbeatMonitor::HeartbeatMonitor(std::vector<std::string> services, Clock::duration timeout,
                                   Clock::time_point start)
    : timeout_(timeout), start_(start) {
  if (timeout <= Clock::duration::zero()) throw std::invalid_argument("heartbeat timeout must be > 0");
  for (auto& s : services) entries_.push_back(Entry{std::move(s)});
}

int HeartbeatMonitor::IndexOf(const std::string& service) const {
  for (size_t i = 0; i < entries_.size(); ++i) {
    if (entries_[i].name == service) return static_cast<int>(i);
  }
  return -1;
}

void HeartbeatMonitor::Seen(const std::string& service, int32_t pid, uint32_t state, Clock::time_point at) {
  const int i = IndexOf(service);
  if (i < 0) return;
  Entry* e = &entries_[static_cast<size_t>(i)];
  if (e->seen && pid != e->pid) e->restarts++;
  e->seen = true;
  e->pid = pid;
  e->state = state;
  if (at > e->last) e->last = at;
  e->count++;
}

std::string HeartbeatMonitor::Missing(Clock::time_point now, std::string* why) const {
  for (const auto& e : entries_) {
    std::ostringstream s;
    if (!e.seen) {
      if (now - start_ <= timeout_) continue;
      s << "never heard from";
    } else if (now - e.last > timeout_) {
      s << "no heartbeat for " << std::fixed << std::setprecision(2)
        << std::chrono::duration<double>(now - e.last).count() << " s";
    } else if (e.state == hfv::msg::SERVICE_FAULT) {
      s << "state FAULT";
    } else if (e.state == hfv::msg::SERVICE_STOPPING) {
      s << "state STOPPING";
    } else {
      continue;
    }
    if (why != nullptr) *why = s.str();
    return e.name;
  }
  if (why != nullptr) why->clear();
  return "";
}

uint64_t HeartbeatMonitor::Count(const std::string& service) const {
  const int i = IndexOf(service);
  return i < 0 ? 0 : entries_[static_cast<size_t>(i)].count;
}

uint32_t HeartbeatMonitor::Restarts(const std::string& service) const {
  const int i = IndexOf(service);
  return i < 0 ? 0 : entries_[static_cast<size_t>(i)].restarts;
}

}  // namespace hfv::service
