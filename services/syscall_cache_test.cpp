// syscall_cache.cpp, linked into this test as into every service: getpid() and syscall(SYS_gettid) answer what the
// kernel would, in every thread and in a forked child, and every other syscall() reaches the kernel unchanged.
#include <dlfcn.h>
#include <errno.h>
#include <gtest/gtest.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstring>
#include <thread>

namespace {

// The kernel's answers, through glibc's own wrappers (which do not go through syscall()).
pid_t KernelTid() { return ::gettid(); }

TEST(SyscallCache, TheCacheIsTheOneLinked) {
  // The executable's definitions are the ones every library calls: the lookup from the start finds them, and
  // the C library's are found only after them.
  for (const char* name : {"syscall", "getpid"}) {
    void* first = dlsym(RTLD_DEFAULT, name);
    void* libc = dlsym(RTLD_NEXT, name);
    EXPECT_NE(first, nullptr) << name;
    EXPECT_NE(libc, nullptr) << name;
    EXPECT_NE(first, libc) << name << ": the C library's definition comes first; the cache is not linked";
  }
}

TEST(SyscallCache, ProcessAndThreadIdsAreTheKernels) {
  const pid_t pid = getpid();
  EXPECT_EQ(pid, static_cast<pid_t>(syscall(SYS_getpid)));  // passed on, not cached
  EXPECT_EQ(getpid(), pid);
  EXPECT_EQ(static_cast<pid_t>(syscall(SYS_gettid)), KernelTid());
  EXPECT_EQ(static_cast<pid_t>(syscall(SYS_gettid)), KernelTid());  // the cached answer
  pid_t other = 0, other_kernel = 0;
  std::thread t([&] {
    other = static_cast<pid_t>(syscall(SYS_gettid));
    other_kernel = KernelTid();
  });
  t.join();
  EXPECT_EQ(other, other_kernel);
  EXPECT_NE(other, static_cast<pid_t>(syscall(SYS_gettid)));
}

TEST(SyscallCache, AForkedChildHasItsOwnIds) {
  const pid_t parent = getpid();
  (void)syscall(SYS_gettid);  // both cached in the parent before the fork
  int fds[2];
  ASSERT_EQ(pipe(fds), 0);
  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    pid_t ids[4] = {getpid(), static_cast<pid_t>(syscall(SYS_getpid)), static_cast<pid_t>(syscall(SYS_gettid)),
                    KernelTid()};
    const ssize_t n = write(fds[1], ids, sizeof ids);
    _exit(n == static_cast<ssize_t>(sizeof ids) ? 0 : 1);
  }
  pid_t ids[4] = {};
  ASSERT_EQ(read(fds[0], ids, sizeof ids), static_cast<ssize_t>(sizeof ids));
  int status = 0;
  ASSERT_EQ(waitpid(child, &status, 0), child);
  close(fds[0]);
  close(fds[1]);
  EXPECT_EQ(ids[0], child);
  EXPECT_EQ(ids[1], child);
  EXPECT_EQ(ids[2], ids[3]);
  EXPECT_NE(ids[0], parent);
  EXPECT_EQ(getpid(), parent);
}

TEST(SyscallCache, OtherCallsPassThroughWithArgumentsAndErrno) {
  int fds[2];
  ASSERT_EQ(syscall(SYS_pipe2, fds, 0), 0);
  const char text[] = "six words pass";
  EXPECT_EQ(syscall(SYS_write, fds[1], text, sizeof text), static_cast<long>(sizeof text));
  char got[sizeof text] = {};
  EXPECT_EQ(syscall(SYS_read, fds[0], got, sizeof got), static_cast<long>(sizeof got));
  EXPECT_EQ(std::memcmp(got, text, sizeof text), 0);
  EXPECT_EQ(syscall(SYS_close, fds[0]), 0);
  EXPECT_EQ(syscall(SYS_close, fds[1]), 0);
  errno = 0;
  EXPECT_EQ(syscall(SYS_close, -1), -1);
  EXPECT_EQ(errno, EBADF);
}

}  // namespace
