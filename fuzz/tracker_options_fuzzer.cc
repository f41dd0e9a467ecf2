// libFuzzer entry: TrackerOptionsFromJson on arbitrary bytes. Parsed options must pass
// TrackerOptions::Check (the reader's promise); InvalidArgument is the only accepted error.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "semvis/core/check.h"
#include "semvis/track/tracker_io.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  try {
    const semvis::TrackerOptions options = semvis::TrackerOptionsFromJson(text, "fuzz.json");
    if (!options.Check()) __builtin_trap();
  } catch (const semvis::InvalidArgument&) {
  }
  return 0;
}
