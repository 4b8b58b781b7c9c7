#pragma once
// A thread that runs the tasks handed to it, one after the other.

#include <condition_variable>
#include <deque>
#include <functional>
#include <future>
#include <memory>
#include <mutex>
#include <thread>
#include <type_traits>

namespace thorgrasp::app {

/// One thread kept for the tasks handed to it, run in the order given. Waking a thread that is
/// already there takes less than starting one, which std::async does for every task: the episode
/// hands this its frames' depth halves thirty times a simulated second.
class Worker {
 public:
  Worker();
  ~Worker();  ///< runs what was handed over, then ends the thread
  Worker(const Worker&) = delete;
  Worker& operator=(const Worker&) = delete;

  /// Hands a task over; its result (or its exception) comes through the future.
  template <class Task>
  std::future<std::invoke_result_t<Task>> run(Task task) {
    using Result = std::invoke_result_t<Task>;
    auto packaged = std::make_shared<std::packaged_task<Result()>>(std::move(task));
    std::future<Result> result = packaged->get_future();
    push([packaged] { (*packaged)(); });
    return result;
  }

 private:
  void push(std::function<void()> task);
  void loop();

  std::mutex mutex_;
  std::condition_variable wake_;
  std::deque<std::function<void()>> tasks_;
  bool stopping_ = false;
  std::thread thread_;  ///< last: started once the rest is there
};

}  // namespace thorgrasp::app
