#pragma once
/// \file
/// OpenMP glue that compiles to serial code without -fopenmp (and without unknown-pragma
/// warnings): `CADFIT_OMP(parallel for schedule(static))` expands to the pragma only under
/// OpenMP. Every parallel loop in cadfit writes per-index results or per-block partial sums
/// that are reduced in a fixed order afterwards, so results are identical for any thread count.

#include <algorithm>
#include <concepts>
#include <cstddef>
#include <exception>
#include <thread>
#include <vector>

#if defined(_OPENMP)
#include <omp.h>
#define CADFIT_DETAIL_PRAGMA(x) _Pragma(#x)
#define CADFIT_OMP(directive) CADFIT_DETAIL_PRAGMA(omp directive)
#else
#define CADFIT_OMP(directive)
#endif

namespace cadfit {

/// The number of threads an OpenMP parallel region would use now (1 without OpenMP).
[[nodiscard]] inline int max_threads() noexcept {
#if defined(_OPENMP)
  return omp_get_max_threads();
#else
  return 1;
#endif
}

/// The calling thread's index inside a parallel region (0 without OpenMP).
[[nodiscard]] inline int thread_index() noexcept {
#if defined(_OPENMP)
  return omp_get_thread_num();
#else
  return 0;
#endif
}

/// The most threads cadfit asks OpenMP for: 4 × the machine's hardware threads (at least 4).
/// More only oversubscribes the cores, and an unbounded count reaches OpenMP's thread creation
/// (100000 made libgomp crash). `set_threads` and `OpenMP::threads()` clamp to it.
/// Read once per process: `hardware_concurrency` reads sysfs on every call (glibc), which cost
/// 5.6% of a one-thread RGB-D fit when every parallel loop asked for it.
[[nodiscard]] inline int thread_cap() noexcept {
  static const int cap = [] {
    const unsigned hw = std::thread::hardware_concurrency();
    return 4 * (hw > 0 ? static_cast<int>(std::min(hw, 1u << 20)) : 1);
  }();
  return cap;
}

/// Sets the thread count of later parallel regions, clamped to `thread_cap()` (no-op without
/// OpenMP).
inline void set_threads(int n) noexcept {
#if defined(_OPENMP)
  if (n > 0) omp_set_num_threads(std::min(n, thread_cap()));
#else
  (void)n;
#endif
}

}  // namespace cadfit

namespace cadfit {

/// Parallel policy: run on the calling thread only.
struct Serial {
  /// Always 1.
  [[nodiscard]] static constexpr int threads() noexcept { return 1; }
};

/// Parallel policy: OpenMP threads (`threads == 0`: the machine's count, never more; any count
/// is clamped to `thread_cap()`). Without -fopenmp it runs serially. Results are identical to
/// `Serial` (fixed-order reductions).
struct OpenMP {
  int thread_count = 0;  ///< 0 = omp_get_max_threads()
  /// The count to use: `thread_count` clamped to `thread_cap()`, or OpenMP's current count.
  [[nodiscard]] int threads() const noexcept {
    return thread_count > 0 ? std::min(thread_count, thread_cap()) : max_threads();
  }
};

/// What a parallel policy must offer: `threads()`, the number of threads to use (≥ 1).
template <class P>
concept ParallelPolicy = requires(const P& p) {
  { p.threads() } -> std::convertible_to<int>;
};

namespace detail {
/// Calls `f(i)` for i in [0, n) on `threads` threads (static schedule; clamped to
/// `thread_cap()`). `f` must only write state owned by index i.
template <class F>
void parallel_for(int threads, std::ptrdiff_t n, F&& f) {
#if defined(_OPENMP)
  threads = std::min(threads, thread_cap());
  if (threads > 1 && n > 1) {
    CADFIT_OMP(parallel for num_threads(threads) schedule(static))
    for (std::ptrdiff_t i = 0; i < n; ++i) f(i);
    return;
  }
#else
  (void)threads;
#endif
  for (std::ptrdiff_t i = 0; i < n; ++i) f(i);
}

/// `parallel_for` with a dynamic schedule (one index at a time): for a few coarse work items of
/// uneven cost (e.g. ≤ 16 chunks). The same contract as `parallel_for`: `f(i)` must only write
/// state owned by index i, so which thread runs an index never changes a result.
template <class F>
void parallel_for_dynamic(int threads, std::ptrdiff_t n, F&& f) {
#if defined(_OPENMP)
  threads = std::min(threads, thread_cap());
  if (threads > 1 && n > 1) {
    CADFIT_OMP(parallel for num_threads(threads) schedule(dynamic, 1))
    for (std::ptrdiff_t i = 0; i < n; ++i) f(i);
    return;
  }
#else
  (void)threads;
#endif
  for (std::ptrdiff_t i = 0; i < n; ++i) f(i);
}

/// `parallel_for_dynamic` for work items that may throw: every `f(i)` runs (one index at a time,
/// dynamic schedule); an exception is caught per index, and when any index threw, the exception
/// of the lowest such index is rethrown after all have finished, which is the exception a
/// serial loop that stops at the first throw gives. So an error leaves OpenMP's region
/// cleanly (an exception escaping a parallel region ends the program) and the caller sees what
/// one thread would show. The same contract as `parallel_for`: `f(i)` writes only state owned
/// by index i.
template <class F>
void parallel_tasks(int threads, std::ptrdiff_t n, F&& f) {
  if (n <= 0) return;
  std::vector<std::exception_ptr> errors(static_cast<std::size_t>(n));
  parallel_for_dynamic(threads, n, [&](std::ptrdiff_t i) {
    try {
      f(i);
    } catch (...) {
      errors[static_cast<std::size_t>(i)] = std::current_exception();
    }
  });
  for (const std::exception_ptr& e : errors)
    if (e) std::rethrow_exception(e);
}

/// Fixed-order blocked reduction: splits [0, n) into blocks of `block_size` indices, computes
/// `partials[b] = partial(begin, end)` for every block on `threads` threads, then folds them into
/// `total` in block order with `merge(total, partials[b])`. The block layout and the fold order do
/// not depend on the thread count, so neither do the bits of `total`. `partials` is storage the
/// caller keeps across calls (resized to the block count; nothing is allocated once it has
/// grown). `T` must be default-constructible and assignable.
template <class T, class Partial, class Merge>
void blocked_reduce(int threads, std::ptrdiff_t n, std::ptrdiff_t block_size,
                    std::vector<T>& partials, T& total, Partial&& partial, Merge&& merge) {
  const std::ptrdiff_t blocks = n > 0 ? (n + block_size - 1) / block_size : 0;
  partials.resize(static_cast<std::size_t>(blocks));
  parallel_for(threads, blocks, [&](std::ptrdiff_t b) {
    const std::ptrdiff_t begin = b * block_size;
    const std::ptrdiff_t end = begin + block_size < n ? begin + block_size : n;
    partials[static_cast<std::size_t>(b)] = partial(begin, end);
  });
  for (std::ptrdiff_t b = 0; b < blocks; ++b) merge(total, partials[static_cast<std::size_t>(b)]);
}
}  // namespace detail

}  // namespace cadfit
