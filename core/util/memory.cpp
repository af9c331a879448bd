#include "core/util/memory.h"

#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace pleno {

void release_free_memory() {
#if defined(__GLIBC__)
  malloc_trim(0);
#endif
}

}  // namespace pleno
