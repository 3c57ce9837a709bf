// What one delivered sample costs below DDS (docs/PERFORMANCE.md §What a delivered sample costs; label bench,
// numbers only, nothing asserted): two processes (fork) pass a 200-byte message back and forth, one in flight, the
// reader of each hop asleep until it comes, as a service's step waits in the loop; over
//   udp  a datagram socket on 127.0.0.1 each (sendto, a blocking recv), what Fast DDS's UDPv4 transport uses;
//   shm  a slot in shared memory per direction, the reader asleep on a futex (FUTEX_WAIT, woken by FUTEX_WAKE):
//        the least a shared-memory transport could do per sample.
// For each: the one-way time (round trip / 2, the mean over --samples) and the CPU of both processes (every thread,
// CLOCK_PROCESS_CPUTIME_ID) per delivery; a round trip that does not come back within 2 s fails the run.
// transport_bench gives the same two figures through Fast DDS.
// Usage: socket_floor_bench [--samples N] [--port P] [--json FILE] (run inside tests/integration/netns_run.sh:
//        it binds two UDP ports on 127.0.0.1).
#include <arpa/inet.h>
#include <linux/futex.h>
#include <netinet/in.h>
#include <sys/mman.h>
#include <sys/socket.h>
#include <sys/syscall.h>
#include <sys/time.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <fstream>
#include <new>
#include <string>

namespace {

constexpr int kMessageBytes = 200;

int64_t ClockNs(clockid_t id) {
  timespec t{};
  clock_gettime(id, &t);
  return static_cast<int64_t>(t.tv_sec) * 1000000000LL + t.tv_nsec;
}

// One direction in shared memory: the message, a sequence number the reader sleeps on, and whether it sleeps.
struct Slot {
  std::atomic<uint32_t> seq{0};
  std::atomic<uint32_t> sleeping{0};
  char data[kMessageBytes];
};
struct Shared {
  Slot to_echo, to_ping;
  std::atomic<int64_t> echo_cpu_ns{0};
};

// A message lost or a side gone: each wait gives up after this, and the run fails.
constexpr int kPatienceS = 2;

long Futex(std::atomic<uint32_t>* word, int op, uint32_t value, const timespec* timeout = nullptr) {
  return syscall(SYS_futex, reinterpret_cast<uint32_t*>(word), op, value, timeout, nullptr, 0);
}

void Put(Slot& s, const char* msg) {
  std::memcpy(s.data, msg, kMessageBytes);
  s.seq.fetch_add(1);
  if (s.sleeping.load() != 0) Futex(&s.seq, FUTEX_WAKE, 1);
}

// False when nothing came within kPatienceS.
bool Take(Slot& s, uint32_t* seen, char* msg) {
  const int64_t give_up = ClockNs(CLOCK_MONOTONIC) + kPatienceS * 1000000000LL;
  for (;;) {
    const uint32_t now = s.seq.load();
    if (now != *seen) {
      *seen = now;
      break;
    }
    if (ClockNs(CLOCK_MONOTONIC) > give_up) return false;
    const timespec timeout{kPatienceS, 0};
    s.sleeping.store(1);
    if (s.seq.load() == now) Futex(&s.seq, FUTEX_WAIT, now, &timeout);  // returns at once if it moved meanwhile
    s.sleeping.store(0);
  }
  std::memcpy(msg, s.data, kMessageBytes);
  return true;
}

struct Result {
  double one_way_us = 0, cpu_per_delivery_us = 0;
};

// Runs `samples` round trips; false if the sockets could not be set up.
bool Run(bool udp, int samples, int port, Result* r) {
  void* mem = mmap(nullptr, sizeof(Shared), PROT_READ | PROT_WRITE, MAP_SHARED | MAP_ANONYMOUS, -1, 0);
  if (mem == MAP_FAILED) return false;
  Shared* shm = new (mem) Shared;
  int ping = -1, echo = -1;
  sockaddr_in ping_addr{}, echo_addr{};
  if (udp) {
    ping = socket(AF_INET, SOCK_DGRAM, 0);
    echo = socket(AF_INET, SOCK_DGRAM, 0);
    for (sockaddr_in* a : {&ping_addr, &echo_addr}) {
      a->sin_family = AF_INET;
      a->sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    }
    ping_addr.sin_port = htons(static_cast<uint16_t>(port));
    echo_addr.sin_port = htons(static_cast<uint16_t>(port + 1));
    const timeval patience{kPatienceS, 0};
    if (ping < 0 || echo < 0 || bind(ping, reinterpret_cast<sockaddr*>(&ping_addr), sizeof ping_addr) != 0 ||
        bind(echo, reinterpret_cast<sockaddr*>(&echo_addr), sizeof echo_addr) != 0 ||
        setsockopt(ping, SOL_SOCKET, SO_RCVTIMEO, &patience, sizeof patience) != 0 ||
        setsockopt(echo, SOL_SOCKET, SO_RCVTIMEO, &patience, sizeof patience) != 0) {
      std::perror("socket_floor_bench: udp");
      if (ping >= 0) close(ping);
      if (echo >= 0) close(echo);
      munmap(mem, sizeof(Shared));
      return false;
    }
  }
  char msg[kMessageBytes] = {};
  const pid_t child = fork();
  if (child == 0) {
    uint32_t seen = 0;
    const int64_t c0 = ClockNs(CLOCK_PROCESS_CPUTIME_ID);
    int echoed = 0;
    for (; echoed < samples; ++echoed) {
      if (udp) {
        if (recv(echo, msg, sizeof msg, 0) < 0) break;
        sendto(echo, msg, sizeof msg, 0, reinterpret_cast<sockaddr*>(&ping_addr), sizeof ping_addr);
      } else {
        if (!Take(shm->to_echo, &seen, msg)) break;
        Put(shm->to_ping, msg);
      }
    }
    shm->echo_cpu_ns = ClockNs(CLOCK_PROCESS_CPUTIME_ID) - c0;
    _exit(echoed == samples ? 0 : 1);
  }
  uint32_t seen = 0;
  const int64_t c0 = ClockNs(CLOCK_PROCESS_CPUTIME_ID), t0 = ClockNs(CLOCK_MONOTONIC);
  int done = 0;
  for (; done < samples; ++done) {
    std::memcpy(msg, &done, sizeof done);
    if (udp) {
      sendto(ping, msg, sizeof msg, 0, reinterpret_cast<sockaddr*>(&echo_addr), sizeof echo_addr);
      if (recv(ping, msg, sizeof msg, 0) < 0) break;
    } else {
      Put(shm->to_echo, msg);
      if (!Take(shm->to_ping, &seen, msg)) break;
    }
  }
  const int64_t t1 = ClockNs(CLOCK_MONOTONIC), c1 = ClockNs(CLOCK_PROCESS_CPUTIME_ID);
  int status = 0;
  waitpid(child, &status, 0);
  r->one_way_us = static_cast<double>(t1 - t0) / (2.0 * samples) * 1e-3;
  r->cpu_per_delivery_us = static_cast<double>((c1 - c0) + shm->echo_cpu_ns.load()) / (2.0 * samples) * 1e-3;
  if (udp) {
    close(ping);
    close(echo);
  }
  munmap(mem, sizeof(Shared));
  if (done < samples) {
    std::fprintf(stderr, "socket_floor_bench: %s: round trip %d of %d did not come back within %d s\n",
                 udp ? "udp" : "shm", done + 1, samples, kPatienceS);
    return false;
  }
  return WIFEXITED(status) && WEXITSTATUS(status) == 0;
}

}  // namespace

int main(int argc, char** argv) {
  int samples = 5000, port = 47200;
  std::string json;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i], v = argv[i + 1];
    if (a == "--samples") {
      samples = std::max(10, std::atoi(v.c_str()));
    } else if (a == "--port") {
      port = std::atoi(v.c_str());
    } else if (a == "--json") {
      json = v;
    } else {
      std::fprintf(stderr, "socket_floor_bench: unknown option %s\n", a.c_str());
      return 2;
    }
  }
  Result udp, shm;
  if (!Run(true, samples, port, &udp) || !Run(false, samples, port, &shm)) return 1;
  std::printf("socket_floor_bench: %d round trips of %d bytes, one in flight, the reader asleep until it comes\n",
              samples, kMessageBytes);
  std::printf("  udp (127.0.0.1)        one-way %6.1f us, CPU of both processes %6.1f us a delivery\n", udp.one_way_us,
              udp.cpu_per_delivery_us);
  std::printf("  shared memory + futex  one-way %6.1f us, CPU of both processes %6.1f us a delivery\n", shm.one_way_us,
              shm.cpu_per_delivery_us);
  if (!json.empty()) {
    std::ofstream f(json);
    f << "{\"samples\": " << samples << ", \"bytes\": " << kMessageBytes << ", \"udp\": {\"one_way_us\": "
      << udp.one_way_us << ", \"cpu_per_delivery_us\": " << udp.cpu_per_delivery_us
      << "}, \"shm_futex\": {\"one_way_us\": " << shm.one_way_us
      << ", \"cpu_per_delivery_us\": " << shm.cpu_per_delivery_us << "}}\n";
  }
  return 0;
}
