#pragma once
// Shared by the fuzz targets (tests/fuzz/fuzz_*.cpp): a scratch folder per process, fixture
// images written with Pleno's own writers, and the rule every target enforces.
//
// The rule: bad input must end in pleno::Error (a one-line message naming the file and field).
// Any other exception escaping a loader (a raw nlohmann::json type_error, std::bad_alloc,
// std::out_of_range, ...) is a bug: the target prints it and aborts, so libFuzzer keeps the
// input as a crash and the regression run (fuzz_regression) fails.
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>

namespace pleno::fuzz {

// <tmp>/pleno_fuzz_<name>_<pid>/, created empty on first use and removed at normal exit.
// Uses /dev/shm when it exists: the targets write their input to a file on every run.
const std::filesystem::path& scratch_dir(const std::string& name);

// Writes size bytes to path (parents created). Aborts on failure: the harness, not the input, broke.
void write_bytes(const std::filesystem::path& path, const uint8_t* data, size_t size);
// Removes path if it exists.
void remove_file(const std::filesystem::path& path);

// Quiet logging (once); loaders log every success, which would flood libFuzzer's output.
void quiet_logs();

// Small valid images for the dataset targets, all made by Pleno's writers:
//   r_0.png 4x4 RGB, r_1.png 4x4 RGBA, r_2.jpg 4x4 RGB, r_3.exr 4x4 RGB float, r_4.png 4x4
//   16-bit RGB, r_5.png 6x3 grey, r_0_depth.exr 4x4 Z, train/r_0.png 4x4 RGB.
void write_fixture_images(const std::filesystem::path& dir);

// Runs fn (which feeds the input to Pleno). pleno::Error is the expected outcome of bad input
// and is swallowed; any other exception aborts with `what` and the exception's message.
template <class F>
void expect_only_pleno_errors(const char* what, F&& fn);

[[noreturn]] void unexpected_exception(const char* what, const char* type, const char* message);
// With PLENO_FUZZ_VERBOSE=1 in the environment, prints each call's outcome ("ok" or the
// pleno::Error message; to see how deep the seeds get); otherwise silent.
void note_outcome(const char* what, const char* message);

}  // namespace pleno::fuzz

#include <exception>
#include <new>

#include "core/util/error.h"

namespace pleno::fuzz {

template <class F>
void expect_only_pleno_errors(const char* what, F&& fn) {
  try {
    fn();
    note_outcome(what, nullptr);
  } catch (const pleno::Error& e) {
    note_outcome(what, e.what());  // bad input, reported as designed
  } catch (const std::bad_alloc& e) {
    unexpected_exception(what, "std::bad_alloc", e.what());
  } catch (const std::exception& e) {
    unexpected_exception(what, "std::exception (not pleno::Error)", e.what());
  } catch (...) {
    unexpected_exception(what, "unknown exception", "");
  }
}

}  // namespace pleno::fuzz
