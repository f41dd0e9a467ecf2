// Shared by the evaluation programs (semvis_sfm_eval, semvis_track_eval, semvis_live_eval):
// never installed (the install skips src/semvis/eval/).
#pragma once

#include <cstdio>
#include <string>

namespace semvis::eval {

// One number formatted with a printf format, for the markdown tables.
inline std::string Fmt(const char* format, double a) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), format, a);
  return buf;
}

}  // namespace semvis::eval
