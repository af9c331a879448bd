#include "core/util/fault_injection.h"

#include <algorithm>
#include <atomic>
#include <charconv>
#include <cstdlib>
#include <cstring>
#include <mutex>
#include <string>

#include "core/util/error.h"

namespace pleno {
namespace {

constexpr int64_t kOff = -1;
std::atomic<int64_t> g_write_budget{kOff};  // bytes still allowed; kOff: disarmed
std::atomic<int64_t> g_step_countdown{0};   // steps until the fault; <= 0: disarmed
std::once_flag g_env_once;

int64_t env_number(const char* name, int64_t fallback) {
  const char* s = std::getenv(name);
  if (!s || !*s) return fallback;
  int64_t v = 0;
  const char* end = s + std::strlen(s);
  auto [ptr, ec] = std::from_chars(s, end, v);
  if (ec != std::errc() || ptr != end)
    throw_error(std::string("environment variable ") + name, "", std::string("expected an integer, got \"") + s + "\"");
  return v;
}

// The environment arms faults for whole-program tests; code that arms them later wins.
void init_from_env() {
  std::call_once(g_env_once, [] {
    g_write_budget = std::max<int64_t>(kOff, env_number("PLENO_FAULT_WRITE_AFTER_BYTES", kOff));
    g_step_countdown = env_number("PLENO_FAULT_STEP_AFTER", 0);
  });
}

}  // namespace

void set_write_fault_after_bytes(int64_t bytes) {
  init_from_env();
  g_write_budget = bytes < 0 ? kOff : bytes;
}

uint64_t injected_write_allowance(uint64_t bytes) {
  init_from_env();
  int64_t budget = g_write_budget.load(std::memory_order_relaxed);
  while (budget != kOff) {
    const uint64_t allowed = std::min<uint64_t>(bytes, uint64_t(budget));
    if (g_write_budget.compare_exchange_weak(budget, budget - int64_t(allowed))) return allowed;
  }
  return bytes;
}

void set_step_fault_after(int64_t steps) {
  init_from_env();
  g_step_countdown = steps > 0 ? steps : 0;
}

void check_injected_step_fault() {
  init_from_env();
  if (g_step_countdown.load(std::memory_order_relaxed) <= 0) return;
  if (g_step_countdown.fetch_sub(1) == 1)
    throw Error("injected fault: training step failed (PLENO_FAULT_STEP_AFTER / set_step_fault_after)");
}

}  // namespace pleno
