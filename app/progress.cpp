#include "app/progress.h"

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <memory>

#include "core/util/log.h"

namespace pleno::app {

std::string format_duration(double s) {
  if (!std::isfinite(s) || s < 0) return "?";
  const long t = std::lround(s);
  if (t >= 3600) return strprintf("%ld:%02ld:%02ld", t / 3600, (t / 60) % 60, t % 60);
  return strprintf("%ld:%02ld", t / 60, t % 60);
}

std::function<void(size_t, size_t, double)> eval_progress(const std::string& what) {
  const bool tty = ::isatty(STDERR_FILENO) != 0;
  auto last_tenth = std::make_shared<size_t>(0);
  return [what, tty, last_tenth](size_t done, size_t total, double seconds) {
    const double per_view = seconds / double(done);
    const std::string line =
        strprintf("%s: %zu/%zu views, %.2f s/view, elapsed %s, ETA %s", what.c_str(), done, total, per_view,
                  format_duration(seconds).c_str(), format_duration(per_view * double(total - done)).c_str());
    if (tty) {
      std::fprintf(stderr, "\r%s\x1b[K%s", line.c_str(), done == total ? "\n" : "");
    } else {
      const size_t tenth = total > 0 ? 10 * done / total : 10;
      if (tenth <= *last_tenth && done != total) return;
      *last_tenth = tenth;
      std::fprintf(stderr, "%s\n", line.c_str());
    }
    std::fflush(stderr);
  };
}

}  // namespace pleno::app
