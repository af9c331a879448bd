#pragma once
// Keeps the UI thread responsive on a machine whose cores the training and render threads keep
// busy: every other thread of the process that still carries the process's name (the session's
// training thread, the thread pool's workers, the render thread) runs at a lower priority (a
// higher nice value). Mesa's own threads (llvmpipe rasterisers, named "llvmpipe-N") are left
// alone, since the UI frame waits for them. Linux only; elsewhere a no-op.
namespace pleno::ui {

// Call from the UI thread; cheap (reads /proc/self/task), safe to repeat as threads appear.
void lower_worker_priorities(int nice_value = 5);

}  // namespace pleno::ui
