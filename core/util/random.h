#pragma once
// The project's one small random-number toolkit: splitmix64 (Steele, Lea and Flood, 2014) and a
// two-word seed mixer. Fixed integer arithmetic, so initial weights, sample jitter and pixel
// batches are bit-identical on every platform and standard library (std::uniform_*_distribution
// is not specified bit-exactly; std::mt19937_64 is, and is used where a long stream is wanted).
#include <cstdint>

namespace pleno {

inline constexpr uint64_t kSplitMixGamma = 0x9E3779B97F4A7C15ull;  // 2^64 / golden ratio

// splitmix64's output for state z: the hash of one 64-bit value (advance z by kSplitMixGamma
// for the next output of the stream).
constexpr uint64_t splitmix64(uint64_t z) {
  z += kSplitMixGamma;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

// The top 53 bits of x as a double in [0, 1).
constexpr double unit_double(uint64_t x) { return double(x >> 11) * 0x1.0p-53; }

// A splitmix64 stream.
struct SplitMix64 {
  uint64_t state = 0;
  constexpr uint64_t next() {
    const uint64_t out = splitmix64(state);
    state += kSplitMixGamma;
    return out;
  }
  constexpr double uniform() { return unit_double(next()); }  // [0, 1)
  constexpr float uniform_float() { return float(next() >> 40) * 0x1.0p-24f; }  // [0, 1), 24 bits
};

// A seed for stream b of seed a (e.g. (seed, step) or (step seed, ray)): independent of thread
// scheduling. Not splitmix64: a boost-style combine followed by part of a finaliser; changing it
// changes every training run, so it stays as it is.
constexpr uint64_t mix_seeds(uint64_t a, uint64_t b) {
  uint64_t x = a * kSplitMixGamma ^ (b + 0x632BE59BD9B4E019ull + (a << 6) + (a >> 2));
  x ^= x >> 31;
  x *= 0xBF58476D1CE4E5B9ull;
  x ^= x >> 27;
  return x;
}

}  // namespace pleno
