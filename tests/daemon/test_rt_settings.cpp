// The threads' default stack (rt_settings.hpp): set once before any thread starts, it is the
// stack of every thread created afterwards, std::thread included (RSS under mlockall).
#include <gtest/gtest.h>
#include <pthread.h>

#include <thread>

#include "rigdrive/daemon/rt_settings.hpp"

namespace rd = rigdrive::daemon;

namespace {
std::size_t stack_of_a_new_thread() {
  std::size_t size = 0;
  std::thread t([&] {
    pthread_attr_t a;
    if (::pthread_getattr_np(::pthread_self(), &a) == 0) {
      (void)::pthread_attr_getstacksize(&a, &size);
      ::pthread_attr_destroy(&a);
    }
  });
  t.join();
  return size;
}
}  // namespace

TEST(ThreadStack, NewThreadsGetTheSetDefault) {
  const std::size_t before = stack_of_a_new_thread();
  ASSERT_GT(before, 0u);
  ASSERT_EQ(rd::set_default_thread_stack(rd::kThreadStackBytes), 0);
  const std::size_t after = stack_of_a_new_thread();
  // glibc may round up to a page and add the guard: at least the size asked, far below 8 MiB.
  EXPECT_GE(after, rd::kThreadStackBytes);
  EXPECT_LT(after, rd::kThreadStackBytes + 64 * 1024);
  ASSERT_EQ(rd::set_default_thread_stack(3 * rd::kThreadStackBytes), 0);
  EXPECT_GE(stack_of_a_new_thread(), 3 * rd::kThreadStackBytes);
}

TEST(ThreadStack, ATooSmallStackIsRefusedWithItsErrno) {
  EXPECT_EQ(rd::set_default_thread_stack(1), EINVAL);  // below PTHREAD_STACK_MIN
}
