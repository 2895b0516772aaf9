#pragma once
// CPU time of the calling thread, ms: on a shared machine wall time measures the neighbours.
#include <ctime>

namespace valet::cli {

inline double thread_cpu_ms() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

}  // namespace valet::cli
