// Helpers of the ViSP-side programs in bench/visp (C++17, no semvis): ViSP prints model
// summaries on stdout even when not verbose, and the programs read numbers from arguments.
#pragma once

#include <fcntl.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>

namespace semvis::visp_bench {

// Runs `call` with stdout sent to /dev/null, restored also when `call` throws, so that a
// program's own stdout (a table, a JSON summary) stays clean.
template <typename F>
void WithoutStdout(F call) {
  std::fflush(stdout);
  const int saved = dup(1);
  const int null = open("/dev/null", O_WRONLY);
  if (saved >= 0 && null >= 0) dup2(null, 1);
  auto restore = [&] {
    std::fflush(stdout);
    if (saved >= 0) {
      dup2(saved, 1);
      close(saved);
    }
    if (null >= 0) close(null);
  };
  try {
    call();
  } catch (...) {
    restore();
    throw;
  }
  restore();
}

// The whole of `text` as a finite number; false otherwise.
inline bool ParseFiniteNumber(const char* text, double* value) {
  char* end = nullptr;
  *value = std::strtod(text, &end);
  return end != text && *end == '\0' && std::isfinite(*value);
}

}  // namespace semvis::visp_bench
