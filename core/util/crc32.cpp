#include "core/util/crc32.h"

#include <zlib.h>

#include <algorithm>
#include <climits>

namespace pleno {

uint32_t crc32_update(uint32_t crc, const void* data, size_t size) {
  // zlib's CRC-32 takes at most UINT_MAX bytes a call.
  const auto* p = static_cast<const Bytef*>(data);
  uLong c = crc;
  while (size > 0) {
    const size_t n = std::min<size_t>(size, UINT_MAX);
    c = ::crc32(c, p, uInt(n));
    p += n;
    size -= n;
  }
  return uint32_t(c);
}

}  // namespace pleno
