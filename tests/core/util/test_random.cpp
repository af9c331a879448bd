#include "core/util/random.h"

#include <gtest/gtest.h>

namespace pleno {
namespace {

// The published splitmix64 reference stream (seed 1234567), so a change to the constants or the
// order of the steps is caught: every initial weight, jitter and pixel batch depends on them.
TEST(Random, SplitMix64MatchesTheReferenceStream) {
  SplitMix64 rng{1234567};
  EXPECT_EQ(rng.next(), 6457827717110365317ull);
  EXPECT_EQ(rng.next(), 3203168211198807973ull);
  EXPECT_EQ(rng.next(), 9817491932198370423ull);
  // The hash of a value is the stream's output at that state.
  EXPECT_EQ(splitmix64(1234567), 6457827717110365317ull);
  EXPECT_EQ(splitmix64(1234567 + kSplitMixGamma), 3203168211198807973ull);
}

TEST(Random, UnitDoubleIsTheTop53Bits) {
  EXPECT_EQ(unit_double(0), 0.0);
  EXPECT_EQ(unit_double(~0ull), 1.0 - 0x1.0p-53);
  EXPECT_EQ(unit_double(1ull << 63), 0.5);
}

// mix_seeds seeds every training step's rays; its values are pinned so a "tidy-up" cannot
// silently change what a seed trains.
TEST(Random, MixSeedsIsPinned) {
  EXPECT_EQ(mix_seeds(0, 0), 0x23451445d560d209ull);
  EXPECT_NE(mix_seeds(1, 2), mix_seeds(2, 1));
}

}  // namespace
}  // namespace pleno
