#pragma once
// A small persistent thread pool. parallel_for splits [0, n) into one contiguous range per
// worker (static partition), so which thread computes which items never depends on timing:
// per-thread partial results reduced in thread order give bit-identical results run to run
// for the same thread count.
//
// Hand-off between jobs: a worker that finishes spins for a short while (kSpinMicros) watching
// for the next job before it sleeps on the condition variable, and the caller spins the same
// way for the workers to finish. Kernels issue several parallel regions per training step or
// image-fit iteration; a futex sleep and wake-up for each cost ~5% of the exercise's run time.
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace pleno {

class ThreadPool {
 public:
  // n_threads = 0: one per hardware thread. The calling thread is worker 0.
  explicit ThreadPool(int n_threads = 0);
  ~ThreadPool();
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;

  int size() const { return m_n_threads; }

  // Calls fn(begin, end, thread_index) for each thread's share of [0, n), rounded to multiples
  // of `grain` (the last share takes the remainder). Blocks until all are done. Exceptions
  // thrown by fn are rethrown here (the first one). Not re-entrant from inside fn.
  void parallel_for(int64_t n, const std::function<void(int64_t, int64_t, int)>& fn, int64_t grain = 1);

  // Runs fn(thread_index) once on every thread.
  void run_on_all(const std::function<void(int)>& fn);

  // The process-wide pool used by the kernels (created on first use).
  static ThreadPool& global();
  // Sets the global pool's size; only before first use or between jobs.
  static void set_global_threads(int n_threads);

 private:
  void worker_loop(int index);
  static constexpr int kSpinMicros = 50;

  int m_n_threads = 1;
  std::vector<std::thread> m_workers;
  std::mutex m_mutex;
  std::condition_variable m_start_cv;
  std::condition_variable m_done_cv;
  const std::function<void(int)>* m_job = nullptr;
  std::atomic<uint64_t> m_generation{0};
  std::atomic<int> m_pending{0};
  std::atomic<bool> m_stop{false};
  std::exception_ptr m_error;
  std::mutex m_call_mutex;  // serialises concurrent callers from different threads
};

}  // namespace pleno
