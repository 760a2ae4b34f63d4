#include "core/thread_pool.h"

#include <atomic>
#include <numeric>
#include <set>

#include <gtest/gtest.h>

#include "core/error.h"

namespace mvs2 {
namespace {

TEST(ThreadPool, AllCoresByDefault) {
  EXPECT_EQ(EffectiveNumThreads(-1), static_cast<int>(std::max(1u, std::thread::hardware_concurrency())));
  EXPECT_EQ(EffectiveNumThreads(3), 3);
  ThreadPool pool(-1);
  EXPECT_EQ(pool.NumThreads(), EffectiveNumThreads(-1));
}

TEST(ThreadPool, ParallelForVisitsEveryIndexOnce) {
  std::vector<int> visits(10000, 0);
  ThreadPool pool(4);
  pool.ParallelFor(visits.size(), [&](size_t i, int) { visits[i] += 1; });
  EXPECT_EQ(std::accumulate(visits.begin(), visits.end(), 0), 10000);
  EXPECT_EQ(*std::min_element(visits.begin(), visits.end()), 1);
}

TEST(ThreadPool, PerThreadBuffersMergeToTheSerialResult) {
  const int threads = 3;
  std::vector<std::vector<long>> buffers(threads);
  std::set<int> ids;
  std::mutex ids_mutex;
  ParallelFor(1000, threads, [&](size_t i, int thread_id) {
    buffers.at(thread_id).push_back(static_cast<long>(i * i));
    std::lock_guard<std::mutex> lock(ids_mutex);
    ids.insert(thread_id);
  });
  long total = 0;
  size_t count = 0;
  for (const auto& buffer : buffers) {
    total = std::accumulate(buffer.begin(), buffer.end(), total);
    count += buffer.size();
  }
  EXPECT_EQ(count, 1000u);
  EXPECT_EQ(total, 999L * 1000 * 1999 / 6);
  for (int id : ids) EXPECT_TRUE(id >= 0 && id < threads);
}

TEST(ThreadPool, ExceptionsPropagateAndPoolStaysUsable) {
  ThreadPool pool(2);
  EXPECT_THROW(pool.ParallelFor(100,
                                [](size_t i, int) {
                                  if (i == 37) throw Error("view 37 failed");
                                }),
               Error);
  std::atomic<int> count{0};
  pool.ParallelFor(50, [&](size_t, int) { ++count; });
  EXPECT_EQ(count, 50);
  pool.Add([](int) { throw std::runtime_error("task"); });
  EXPECT_THROW(pool.Wait(), std::runtime_error);
  EXPECT_NO_THROW(pool.Wait());
}

TEST(ThreadPool, SingleThreadRunsInOrder) {
  std::vector<size_t> order;
  ParallelFor(20, 1, [&](size_t i, int thread_id) {
    EXPECT_EQ(thread_id, 0);
    order.push_back(i);
  });
  for (size_t i = 0; i < order.size(); ++i) EXPECT_EQ(order[i], i);
}

}  // namespace
}  // namespace mvs2
