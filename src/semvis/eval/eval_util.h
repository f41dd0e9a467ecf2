// Shared by the evaluation programs (semvis_sfm_eval, semvis_track_eval, semvis_live_eval,
// semvis_dense_eval): never installed (the install skips src/semvis/eval/).
#pragma once

#include <cstdio>
#include <exception>
#include <stdexcept>
#include <string>

#include "semvis/core/check.h"

namespace semvis::eval {

// One number formatted with a printf format, for the markdown tables.
inline std::string Fmt(const char* format, double a) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), format, a);
  return buf;
}

// An evaluation program's main: runs `run`, and turns an exception into one line "name: what"
// with exit 2 for bad input (InvalidArgument) and 1 for a failure at run time.
inline int RunMain(const char* name, int (*run)(int, char**), int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "%s: %s\n", name, WithoutLocation(e.what()));
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s: %s\n", name, WithoutLocation(e.what()));
    return 1;
  }
}

}  // namespace semvis::eval
