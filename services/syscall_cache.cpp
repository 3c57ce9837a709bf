// Linked into every service executable: the process id and each thread's id answered from memory instead of by a
// system call, for the libraries that ask for them on every sample.
//
// Why: on the machines the loop is measured on (docs/PERFORMANCE.md §Where the system calls go) a system call costs
// about a microsecond, and two libraries make them per message:
//   - Fast DDS 2.9.1 as Debian builds it keeps its debug checks (NDEBUG is not defined), and the reader side of the
//     reliable protocol asserts that it owns a mutex, with syscall(SYS_gettid), several times for every DATA and
//     HEARTBEAT it receives: about 150 calls a lockstep tick over the six services, half of all their system calls;
//   - OpenSSL 3 calls getpid() on every RAND_bytes (its fork check), which DDS Security's AES-GCM calls for the
//     nonce of every encrypted sample.
// Both answers are constant for a thread (a process) until it forks, so they are taken once and kept; a child of
// fork() starts over (pthread_atfork). Every other syscall() is passed on unchanged to the C library's.
//
// These definitions interpose the C library's for the shared libraries too (the executable's dynamic symbols come
// first in the lookup); they are in the executable, not in a library, so that they are linked whether or not
// anything of ours calls them.
#include <unistd.h>  // first: it defines __GLIBC__

#if defined(__linux__) && defined(__GLIBC__)

#include <dlfcn.h>
#include <pthread.h>
#include <sys/syscall.h>

#include <atomic>
#include <cstdarg>

namespace {

using SyscallFn = long (*)(long, ...);
using GetpidFn = pid_t (*)();

std::atomic<SyscallFn> real_syscall{nullptr};
std::atomic<GetpidFn> real_getpid{nullptr};
std::atomic<pid_t> pid_cache{0};
thread_local long tid_cache = 0;

// The C library's function `name`, looked up once (idempotent: two threads that race store the same pointer).
template <class Fn>
Fn Real(std::atomic<Fn>& slot, const char* name) {
  Fn f = slot.load(std::memory_order_acquire);
  if (f == nullptr) {
    f = reinterpret_cast<Fn>(dlsym(RTLD_NEXT, name));
    slot.store(f, std::memory_order_release);
  }
  return f;
}
SyscallFn RealSyscall() { return Real(real_syscall, "syscall"); }
GetpidFn RealGetpid() { return Real(real_getpid, "getpid"); }

// The child of a fork is a new process whose one thread is a new thread.
void ForgetIds() {
  tid_cache = 0;
  pid_cache.store(0, std::memory_order_relaxed);
}

__attribute__((constructor)) void ResolveEarly() {
  RealSyscall();
  RealGetpid();
  pthread_atfork(nullptr, nullptr, ForgetIds);
}

}  // namespace

extern "C" long syscall(long number, ...) noexcept {
  if (number == SYS_gettid) {
    if (tid_cache == 0) tid_cache = RealSyscall()(SYS_gettid);
    return tid_cache;
  }
  // Six argument words, as the kernel takes them (reading more than the caller passed is harmless on Linux's ABIs:
  // the C library's syscall() does the same).
  va_list ap;
  va_start(ap, number);
  const long a1 = va_arg(ap, long), a2 = va_arg(ap, long), a3 = va_arg(ap, long), a4 = va_arg(ap, long),
             a5 = va_arg(ap, long), a6 = va_arg(ap, long);
  va_end(ap);
  return RealSyscall()(number, a1, a2, a3, a4, a5, a6);
}

extern "C" pid_t getpid() noexcept {
  pid_t pid = pid_cache.load(std::memory_order_relaxed);
  if (pid == 0) {
    pid = RealGetpid()();
    pid_cache.store(pid, std::memory_order_relaxed);
  }
  return pid;
}

#endif  // __linux__ && __GLIBC__
