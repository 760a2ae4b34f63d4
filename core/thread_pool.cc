#include "core/thread_pool.h"

#include <atomic>
#include <memory>

namespace mvs2 {

int EffectiveNumThreads(int num_threads) {
  if (num_threads > 0) return num_threads;
  const unsigned hw = std::thread::hardware_concurrency();
  return hw > 0 ? static_cast<int>(hw) : 1;
}

ThreadPool::ThreadPool(int num_threads) {
  const int n = EffectiveNumThreads(num_threads);
  workers_.reserve(n);
  for (int i = 0; i < n; ++i) workers_.emplace_back([this, i] { WorkerLoop(i); });
}

ThreadPool::~ThreadPool() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  work_available_.notify_all();
  for (std::thread& worker : workers_) worker.join();
}

void ThreadPool::Add(std::function<void(int)> fn) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    queue_.push_back(std::move(fn));
  }
  work_available_.notify_one();
}

void ThreadPool::WorkerLoop(int thread_id) {
  while (true) {
    std::function<void(int)> task;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      work_available_.wait(lock, [this] { return stop_ || !queue_.empty(); });
      if (queue_.empty()) return;  // stop_ and nothing left
      task = std::move(queue_.front());
      queue_.pop_front();
      ++running_;
    }
    try {
      task(thread_id);
    } catch (...) {
      std::lock_guard<std::mutex> lock(mutex_);
      if (!first_error_) first_error_ = std::current_exception();
    }
    {
      std::lock_guard<std::mutex> lock(mutex_);
      --running_;
      if (running_ == 0 && queue_.empty()) all_done_.notify_all();
    }
  }
}

void ThreadPool::Wait() {
  std::exception_ptr error;
  {
    std::unique_lock<std::mutex> lock(mutex_);
    all_done_.wait(lock, [this] { return running_ == 0 && queue_.empty(); });
    std::swap(error, first_error_);
  }
  if (error) std::rethrow_exception(error);
}

void ThreadPool::ParallelFor(size_t n, const std::function<void(size_t, int)>& fn) {
  ParallelForAsync(n, fn);
  Wait();
}

void ThreadPool::ParallelForAsync(size_t n, std::function<void(size_t, int)> fn) {
  // Shared by the tasks, so that it lives as long as the last of them.
  struct State {
    std::function<void(size_t, int)> fn;
    size_t n = 0;
    std::atomic<size_t> next{0};
    std::atomic<bool> failed{false};
  };
  auto state = std::make_shared<State>();
  state->fn = std::move(fn);
  state->n = n;
  const size_t tasks = std::min<size_t>(n, workers_.size());
  for (size_t t = 0; t < tasks; ++t) {
    Add([state](int thread_id) {
      for (size_t i = state->next++; i < state->n && !state->failed; i = state->next++) {
        try {
          state->fn(i, thread_id);
        } catch (...) {
          state->failed = true;
          throw;
        }
      }
    });
  }
}

void ParallelFor(size_t n, int num_threads, const std::function<void(size_t, int)>& fn) {
  const int threads = EffectiveNumThreads(num_threads);
  if (threads == 1 || n <= 1) {
    for (size_t i = 0; i < n; ++i) fn(i, 0);
    return;
  }
  ThreadPool pool(std::min<size_t>(threads, n));
  pool.ParallelFor(n, fn);
}

}  // namespace mvs2
