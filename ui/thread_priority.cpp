#include "ui/thread_priority.h"

#if defined(__linux__)
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>
#endif

namespace pleno::ui {

void lower_worker_priorities(int nice_value) {
#if defined(__linux__)
  const long self = syscall(SYS_gettid);
  auto name_of = [](const std::filesystem::path& dir) {
    std::ifstream in(dir / "comm");
    std::string s;
    std::getline(in, s);
    return s;
  };
  std::error_code ec;
  const std::string main_name = name_of(std::filesystem::path("/proc/self/task") / std::to_string(self));
  for (const auto& entry : std::filesystem::directory_iterator("/proc/self/task", ec)) {
    const long tid = std::atol(entry.path().filename().c_str());
    if (tid <= 0 || tid == self) continue;
    const std::string name = name_of(entry.path());
    if (name != main_name && name.rfind("pleno", 0) != 0) continue;
    errno = 0;
    const int current = getpriority(PRIO_PROCESS, id_t(tid));
    if (errno == 0 && current < nice_value) setpriority(PRIO_PROCESS, id_t(tid), nice_value);
  }
#else
  (void)nice_value;
#endif
}

}  // namespace pleno::ui
