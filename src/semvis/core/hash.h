// Bit mixing for deterministic, counter-based pseudo-random numbers (seeded noise that is
// the same for a pixel whatever else is drawn, e.g. region scans vs full frames).
#pragma once

#include <cstdint>

namespace semvis {

// The SplitMix64 finaliser (Steele, Lea and Flood 2014): a bijection on 64-bit words whose
// output bits each depend on every input bit.
inline std::uint64_t SplitMix64(std::uint64_t z) {
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

}  // namespace semvis
