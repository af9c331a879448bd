#pragma once
// Returning freed memory to the operating system.

namespace pleno {

// Hands free heap pages of every malloc arena back to the OS (glibc malloc_trim; a no-op
// elsewhere). glibc keeps freed blocks below its mmap threshold, which it raises after large
// frees, in the heap, so after a big transient (an evaluation's per-batch buffers, a
// full-resolution render) resident memory would stay at the transient's high-water mark. Call it
// after such a transient, not in a hot loop (it walks the arenas: ~1 ms per GB of free heap).
void release_free_memory();

}  // namespace pleno
