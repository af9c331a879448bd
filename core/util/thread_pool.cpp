#include "core/util/thread_pool.h"

#include <algorithm>
#include <chrono>
#include <memory>

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#endif

namespace pleno {

namespace {
inline void cpu_relax() {
#if defined(__x86_64__) || defined(__i386__)
  _mm_pause();
#endif
}

// Spins until done() or `micros` have passed; true when done() held.
template <class Done>
bool spin_until(Done done, int micros) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::microseconds(micros);
  for (;;) {
    for (int i = 0; i < 64; ++i) {
      if (done()) return true;
      cpu_relax();
    }
    if (std::chrono::steady_clock::now() >= deadline) return done();
  }
}
}  // namespace

ThreadPool::ThreadPool(int n_threads) {
  if (n_threads <= 0) n_threads = std::max(1u, std::thread::hardware_concurrency());
  m_n_threads = n_threads;
  for (int i = 1; i < n_threads; ++i) m_workers.emplace_back([this, i] { worker_loop(i); });
}

ThreadPool::~ThreadPool() {
  {
    std::lock_guard<std::mutex> lock(m_mutex);
    m_stop.store(true, std::memory_order_release);
  }
  m_start_cv.notify_all();
  for (auto& t : m_workers) t.join();
}

void ThreadPool::worker_loop(int index) {
  uint64_t seen = 0;
  for (;;) {
    const std::function<void(int)>* job = nullptr;
    auto ready = [&] {
      return m_stop.load(std::memory_order_acquire) || m_generation.load(std::memory_order_acquire) != seen;
    };
    spin_until(ready, kSpinMicros);
    {
      std::unique_lock<std::mutex> lock(m_mutex);
      m_start_cv.wait(lock, ready);
      if (m_stop) return;
      seen = m_generation.load(std::memory_order_relaxed);
      job = m_job;
    }
    try {
      (*job)(index);
    } catch (...) {
      std::lock_guard<std::mutex> lock(m_mutex);
      if (!m_error) m_error = std::current_exception();
    }
    if (m_pending.fetch_sub(1, std::memory_order_acq_rel) == 1) {
      // Under the mutex, so a caller between its predicate check and its wait cannot miss it.
      std::lock_guard<std::mutex> lock(m_mutex);
      m_done_cv.notify_one();
    }
  }
}

void ThreadPool::run_on_all(const std::function<void(int)>& fn) {
  std::lock_guard<std::mutex> call_lock(m_call_mutex);
  if (m_n_threads == 1) {
    fn(0);
    return;
  }
  {
    std::lock_guard<std::mutex> lock(m_mutex);
    m_job = &fn;
    m_pending.store(m_n_threads - 1, std::memory_order_relaxed);
    m_error = nullptr;
    m_generation.fetch_add(1, std::memory_order_release);
  }
  m_start_cv.notify_all();
  std::exception_ptr own_error;
  try {
    fn(0);
  } catch (...) {
    own_error = std::current_exception();
  }
  auto all_done = [&] { return m_pending.load(std::memory_order_acquire) == 0; };
  spin_until(all_done, kSpinMicros);
  std::unique_lock<std::mutex> lock(m_mutex);
  m_done_cv.wait(lock, all_done);
  m_job = nullptr;
  if (own_error) std::rethrow_exception(own_error);
  if (m_error) std::rethrow_exception(m_error);
}

void ThreadPool::parallel_for(int64_t n, const std::function<void(int64_t, int64_t, int)>& fn, int64_t grain) {
  if (n <= 0) return;
  grain = std::max<int64_t>(1, grain);
  const int64_t n_grains = (n + grain - 1) / grain;
  const int t = static_cast<int>(std::min<int64_t>(m_n_threads, n_grains));
  if (t <= 1) {
    fn(0, n, 0);
    return;
  }
  run_on_all([&](int i) {
    if (i >= t) return;
    int64_t g0 = n_grains * i / t, g1 = n_grains * (i + 1) / t;
    int64_t b = g0 * grain, e = std::min(n, g1 * grain);
    if (b < e) fn(b, e, i);
  });
}

namespace {
std::mutex g_global_mutex;
std::unique_ptr<ThreadPool> g_global;
int g_global_threads = 0;
}  // namespace

ThreadPool& ThreadPool::global() {
  std::lock_guard<std::mutex> lock(g_global_mutex);
  if (!g_global) g_global = std::make_unique<ThreadPool>(g_global_threads);
  return *g_global;
}

void ThreadPool::set_global_threads(int n_threads) {
  std::lock_guard<std::mutex> lock(g_global_mutex);
  g_global_threads = n_threads;
  g_global.reset();
}

}  // namespace pleno
