// libFuzzer's entry point for one target, chosen at compile time by PLENO_FUZZ_TARGET (a name
// in fuzz_targets.h's kTargets).
#include <cstdio>
#include <cstdlib>

#include "tests/fuzz/fuzz_targets.h"

#ifndef PLENO_FUZZ_TARGET
#error "compile with -DPLENO_FUZZ_TARGET=\"<target name>\""
#endif

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const pleno::fuzz::TargetFn run = pleno::fuzz::find_target(PLENO_FUZZ_TARGET);
  if (!run) {
    std::fprintf(stderr, "fuzz: unknown target %s\n", PLENO_FUZZ_TARGET);
    std::abort();
  }
  return run(data, size);
}
