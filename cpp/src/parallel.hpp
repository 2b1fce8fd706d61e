// Private to the library: the thread helpers of the HMM kernels. Work is
// split into tasks that each write their own outputs, so results do not
// depend on how many threads run them.
#pragma once

#include <algorithm>
#include <atomic>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

#include "rpdhmm/fwd.hpp"

namespace rpdhmm {
namespace detail {

// The number of threads to use for n_tasks tasks: n_threads, or every core
// when n_threads <= 0, and never more than the tasks.
inline int resolve_threads(int n_threads, Index n_tasks) {
  Index n = n_threads > 0 ? n_threads
                          : static_cast<Index>(std::max(1u, std::thread::hardware_concurrency()));
  return static_cast<int>(std::max<Index>(1, std::min(n, n_tasks)));
}

// body(task, worker) for every task in [0, n_tasks) on n_workers threads; the
// caller is worker 0. The first exception is rethrown after all threads end.
template <class Body>
void parallel_for(Index n_tasks, int n_workers, const Body& body) {
  if (n_workers <= 1) {
    for (Index i = 0; i < n_tasks; ++i) body(i, 0);
    return;
  }
  std::atomic<Index> next{0};
  std::exception_ptr error;
  std::mutex error_mutex;
  auto work = [&](int worker) {
    for (;;) {
      const Index i = next.fetch_add(1);
      if (i >= n_tasks) return;
      try {
        body(i, worker);
      } catch (...) {
        std::lock_guard<std::mutex> lock(error_mutex);
        if (!error) error = std::current_exception();
        next = n_tasks;
        return;
      }
    }
  };
  std::vector<std::thread> threads;
  threads.reserve(static_cast<size_t>(n_workers - 1));
  for (int w = 1; w < n_workers; ++w) threads.emplace_back(work, w);
  work(0);
  for (auto& t : threads) t.join();
  if (error) std::rethrow_exception(error);
}

}  // namespace detail
}  // namespace rpdhmm
