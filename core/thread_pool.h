// A fixed pool of worker threads. Work is handed out per index; results that must not depend on scheduling go
// into per-index outputs, and scratch memory into per-thread buffers indexed by the worker id.
#pragma once

#include <condition_variable>
#include <cstddef>
#include <deque>
#include <exception>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace mvs2 {

// -1 (or 0) means all cores; otherwise the value itself (at least 1).
int EffectiveNumThreads(int num_threads);

class ThreadPool {
 public:
  explicit ThreadPool(int num_threads = -1);
  ~ThreadPool();
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;

  int NumThreads() const { return static_cast<int>(workers_.size()); }

  // Queues fn(thread_id); thread_id is in [0, NumThreads()).
  void Add(std::function<void(int thread_id)> fn);
  // Waits for all queued work. Rethrows the first exception a task threw (later ones are dropped).
  void Wait();

  // Runs fn(i, thread_id) for i in [0, n) on the pool and waits; rethrows the first exception. Once a task
  // has thrown, indices not yet started are skipped.
  void ParallelFor(size_t n, const std::function<void(size_t i, int thread_id)>& fn);
  // The same without waiting: returns at once, Wait() waits for it (and rethrows). The caller may do other work
  // meanwhile; whatever fn reads must outlive the Wait().
  void ParallelForAsync(size_t n, std::function<void(size_t i, int thread_id)> fn);

 private:
  void WorkerLoop(int thread_id);

  std::vector<std::thread> workers_;
  std::deque<std::function<void(int)>> queue_;
  std::mutex mutex_;
  std::condition_variable work_available_;
  std::condition_variable all_done_;
  size_t running_ = 0;
  bool stop_ = false;
  std::exception_ptr first_error_;
};

// Convenience: a temporary pool of `num_threads` (-1 = all cores). With one thread it runs inline, in order.
void ParallelFor(size_t n, int num_threads, const std::function<void(size_t i, int thread_id)>& fn);

}  // namespace mvs2
