// The worker runs what it is handed in order, hands results and exceptions back through the
// futures, takes tasks from its own tasks, and runs everything it was handed before it ends.
#include "app/worker.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <stdexcept>
#include <thread>
#include <vector>

namespace thorgrasp::app {
namespace {

TEST(Worker, RunsTheTasksInTheOrderHandedOverAndReturnsTheirResults) {
  Worker worker;
  std::vector<int> order;  // written by the worker's thread alone, read after the last future
  std::vector<std::future<int>> results;
  for (int i = 0; i < 200; ++i) {
    results.push_back(worker.run([i, &order] {
      if (i % 50 == 0) std::this_thread::sleep_for(std::chrono::milliseconds(2));  // the queue fills meanwhile
      order.push_back(i);
      return i * i;
    }));
  }
  for (int i = 0; i < 200; ++i) EXPECT_EQ(results[i].get(), i * i);
  ASSERT_EQ(order.size(), 200u);
  for (int i = 0; i < 200; ++i) EXPECT_EQ(order[i], i);
}

TEST(Worker, ATasksExceptionComesThroughItsFutureAndTheWorkerGoesOn) {
  Worker worker;
  std::future<void> failing = worker.run([] { throw std::runtime_error("the depth half failed"); });
  std::future<int> next = worker.run([] { return 7; });
  EXPECT_THROW(failing.get(), std::runtime_error);
  EXPECT_EQ(next.get(), 7);
}

TEST(Worker, ATaskMayHandTheWorkerAnotherThatRunsAfterIt) {
  Worker worker;
  std::vector<int> order;
  std::future<int> inner;
  worker.run([&] {
    inner = worker.run([&] {
      order.push_back(2);
      return 2;
    });
    order.push_back(1);
  }).get();
  EXPECT_EQ(inner.get(), 2);
  EXPECT_EQ(order, (std::vector<int>{1, 2}));
}

TEST(Worker, EndsOnlyAfterEveryTaskHandedToItHasRun) {
  std::atomic<int> done{0};
  {
    Worker worker;
    for (int i = 0; i < 100; ++i) {
      worker.run([&done] {
        std::this_thread::sleep_for(std::chrono::microseconds(200));
        ++done;
      });
    }
  }  // the futures were dropped: the destructor still runs all hundred
  EXPECT_EQ(done.load(), 100);
}

}  // namespace
}  // namespace thorgrasp::app
