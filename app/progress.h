#pragma once
// Progress output shared by the commands: durations as m:ss (h:mm:ss past an hour) and the
// evaluation progress line.
#include <cstddef>
#include <functional>
#include <string>

namespace pleno::app {

std::string format_duration(double seconds);  // "?" when not finite or negative

// An EvalOptions::progress callback printing "<what>: i/n views, s/view, elapsed, ETA" on stderr:
// rewritten in place on a terminal, otherwise one line per tenth of the views.
std::function<void(size_t, size_t, double)> eval_progress(const std::string& what);

}  // namespace pleno::app
