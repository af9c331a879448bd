#pragma once
// Test-only fault injection: faults that are hard to provoke for real (a full disk, an exception
// in the middle of a training step) made deterministic, so tests can check that Pleno reports
// them and loses nothing. Disarmed (the default) a check costs two atomic loads.
//
// Faults can be armed from code (unit tests) or, for tests of the whole program (CLI, viewer),
// from the environment, read once at the first check:
//   PLENO_FAULT_WRITE_AFTER_BYTES=N   after N more bytes, every file write fails as on a full
//                                     disk (ENOSPC). Counts the bytes of every file Pleno writes
//                                     through core/util/file_util.h (snapshots, images, metrics, ...).
//   PLENO_FAULT_STEP_AFTER=K          the K-th training step from now (1 = the next) throws
//                                     pleno::Error("injected fault: ..."); once.
#include <cstdint>

namespace pleno {

// Arms (bytes >= 0) or disarms (bytes < 0) the disk-full fault.
void set_write_fault_after_bytes(int64_t bytes);
// Charges `bytes` about to be written against the budget. Returns how many of them may still be
// written (all of them when disarmed); fewer means the write must fail with ENOSPC after those.
uint64_t injected_write_allowance(uint64_t bytes);

// Arms (steps >= 1) or disarms (steps <= 0) the step fault.
void set_step_fault_after(int64_t steps);
// Called at the start of every training step; throws when the armed step is reached.
void check_injected_step_fault();

}  // namespace pleno
