#include "core/util/thread_pool.h"

#include <gtest/gtest.h>

#include <atomic>
#include <numeric>
#include <stdexcept>
#include <thread>

namespace pleno {
namespace {

TEST(ThreadPool, CoversRangeExactlyOnce) {
  ThreadPool pool(3);
  for (int64_t n : {0, 1, 2, 7, 1000, 1001}) {
    std::vector<int> hits(n, 0);
    pool.parallel_for(n, [&](int64_t b, int64_t e, int) {
      for (int64_t i = b; i < e; ++i) hits[i]++;
    }, 4);
    for (int64_t i = 0; i < n; ++i) ASSERT_EQ(hits[i], 1) << n << " " << i;
  }
}

TEST(ThreadPool, PartitionIsStatic) {
  ThreadPool pool(2);
  std::vector<int> owner_a(100), owner_b(100);
  for (auto* owner : {&owner_a, &owner_b})
    pool.parallel_for(100, [&](int64_t b, int64_t e, int t) {
      for (int64_t i = b; i < e; ++i) (*owner)[i] = t;
    });
  EXPECT_EQ(owner_a, owner_b);
}

TEST(ThreadPool, PropagatesExceptions) {
  ThreadPool pool(2);
  EXPECT_THROW(pool.parallel_for(10, [](int64_t, int64_t, int t) {
    if (t == 1) throw std::runtime_error("boom");
  }), std::runtime_error);
  // Still usable afterwards.
  std::atomic<int> sum{0};
  pool.parallel_for(10, [&](int64_t b, int64_t e, int) { sum += int(e - b); });
  EXPECT_EQ(sum.load(), 10);
}

TEST(ThreadPool, ManyShortJobs) {
  ThreadPool pool(2);
  int64_t total = 0;
  for (int k = 0; k < 2000; ++k) {
    std::vector<int64_t> part(2, 0);
    pool.parallel_for(64, [&](int64_t b, int64_t e, int t) { part[t] += e - b; });
    total += part[0] + part[1];
  }
  EXPECT_EQ(total, 2000 * 64);
}

// Two threads sharing one pool, jobs back to back (workers still spinning from the previous job
// when the next arrives) and pools destroyed while their workers spin: every item counted once.
TEST(ThreadPool, ConcurrentCallersAndSpinningHandOff) {
  ThreadPool pool(2);
  std::atomic<int64_t> total{0};
  auto caller = [&] {
    for (int k = 0; k < 500; ++k)
      pool.parallel_for(10, [&](int64_t b, int64_t e, int) { total += e - b; });
  };
  std::thread a(caller), b(caller);
  a.join();
  b.join();
  EXPECT_EQ(total.load(), 2 * 500 * 10);
  for (int k = 0; k < 100; ++k) {
    ThreadPool p(3);
    std::atomic<int> n{0};
    p.run_on_all([&](int) { ++n; });
    ASSERT_EQ(n.load(), 3);
  }
}

}  // namespace
}  // namespace pleno
