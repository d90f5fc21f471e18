#pragma once
/// \file
/// OpenMP glue that compiles to serial code without -fopenmp (and without unknown-pragma
/// warnings): `CADFIT_OMP(parallel for schedule(static))` expands to the pragma only under
/// OpenMP. Every parallel loop in cadfit writes per-index results or per-block partial sums
/// that are reduced in a fixed order afterwards, so results are identical for any thread count.

#include <cstddef>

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

/// Sets the thread count of later parallel regions (no-op without OpenMP).
inline void set_threads(int n) noexcept {
#if defined(_OPENMP)
  if (n > 0) omp_set_num_threads(n);
#else
  (void)n;
#endif
}

}  // namespace cadfit
