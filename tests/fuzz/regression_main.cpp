// Runs a fuzz target over files without libFuzzer: `fuzz_regression TARGET PATH...` feeds every
// file (folders recursively, in name order) to the target once. A target aborts on any failure
// (fuzz_util.h), so a clean exit means every input ended in success or a pleno::Error. Used by
// ctest on the committed corpus tests/fuzz/corpus/<target>/, and to replay a crash file in a
// gcc or ASan build.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "tests/fuzz/fuzz_targets.h"

namespace fs = std::filesystem;

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s TARGET FILE_OR_DIR...\ntargets:", argv[0]);
    for (const auto& t : pleno::fuzz::kTargets) std::fprintf(stderr, " %s", t.name);
    std::fprintf(stderr, "\n");
    return 2;
  }
  const pleno::fuzz::TargetFn run = pleno::fuzz::find_target(argv[1]);
  if (!run) {
    std::fprintf(stderr, "%s: unknown target '%s'\n", argv[0], argv[1]);
    return 2;
  }
  std::vector<fs::path> files;
  for (int i = 2; i < argc; ++i) {
    const fs::path p(argv[i]);
    if (fs::is_directory(p)) {
      for (const auto& e : fs::recursive_directory_iterator(p))
        if (e.is_regular_file()) files.push_back(e.path());
    } else if (fs::is_regular_file(p)) {
      files.push_back(p);
    } else {
      std::fprintf(stderr, "%s: no such file or folder: %s\n", argv[0], argv[i]);
      return 2;
    }
  }
  std::sort(files.begin(), files.end());
  if (files.empty()) {
    std::fprintf(stderr, "%s: no input files\n", argv[0]);
    return 1;
  }
  for (const fs::path& f : files) {
    std::fprintf(stderr, "%s\n", f.c_str());  // the last name printed is the one that crashed
    std::ifstream in(f, std::ios::binary);
    const std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    run(bytes.data(), bytes.size());
  }
  std::printf("fuzz_regression %s: %zu inputs, none crashed\n", argv[1], files.size());
  return 0;
}
