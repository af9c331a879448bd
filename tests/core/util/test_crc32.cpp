#include "core/util/crc32.h"

#include <gtest/gtest.h>

#include <cstring>

TEST(Crc32, KnownVector) {
  const char* s = "123456789";
  EXPECT_EQ(pleno::crc32(s, std::strlen(s)), 0xCBF43926u);
}

TEST(Crc32, Incremental) {
  const char* s = "hello, world";
  uint32_t a = pleno::crc32_update(pleno::crc32_update(0, s, 5), s + 5, std::strlen(s) - 5);
  EXPECT_EQ(a, pleno::crc32(s, std::strlen(s)));
}
