// libFuzzer entry: ConstraintsFromJson on arbitrary bytes, for three named bodies, in SE(3)
// or SE(2) by the first byte. A parsed set must pass ConstraintSet::Check and group its
// bodies; InvalidArgument is the only accepted error.
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "semvis/core/check.h"
#include "semvis/track/tracker_io.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  const bool se2 = data[0] & 1;
  const std::string_view text(reinterpret_cast<const char*>(data) + 1, size - 1);
  const std::vector<std::string> bodies = {"gripper_left", "gripper_right", "probe"};
  semvis::ConstraintSet set;
  try {
    set = semvis::ConstraintsFromJson(text, "fuzz.json", bodies, se2);
  } catch (const semvis::InvalidArgument&) {
    return 0;
  }
  set.Check(static_cast<int>(bodies.size()), se2);  // throws: a finding
  std::size_t grouped = 0;
  for (const std::vector<int>& group : semvis::CoupledGroups(set, 3)) grouped += group.size();
  if (grouped != bodies.size()) __builtin_trap();
  return 0;
}
