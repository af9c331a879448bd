#pragma once
// CRC-32 (IEEE 802.3, as zlib and PNG), computed by zlib: crc32_update(crc32_update(0, a), b) ==
// crc32 of a+b. Snapshots and the render manifest store it.
#include <cstddef>
#include <cstdint>

namespace pleno {

uint32_t crc32_update(uint32_t crc, const void* data, size_t size);
inline uint32_t crc32(const void* data, size_t size) { return crc32_update(0, data, size); }

}  // namespace pleno
