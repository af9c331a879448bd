// Fuzz target: a snapshot file as `pleno eval`, `pleno train --resume` and the viewer open it:
// load_snapshot, then restoring the model and trainer state from the parsed config, then a tiny
// render with the restored parameters.
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "core/util/crc32.h"
#include "core/data/dataset.h"
#include "core/nerf/nerf_model.h"
#include "core/nerf/snapshot.h"
#include "core/nerf/trainer.h"
#include "tests/fuzz/fuzz_targets.h"
#include "tests/fuzz/fuzz_util.h"

namespace pleno::fuzz {
namespace {

// One 2x2 view: Trainer needs a dataset with a training view to restore into.
std::shared_ptr<const Dataset> tiny_dataset() {
  auto ds = std::make_shared<Dataset>();
  View v;
  v.name = "train/0";
  v.intrinsics.width = v.intrinsics.height = 2;
  v.intrinsics.fx = v.intrinsics.fy = 2.0;
  v.intrinsics.cx = v.intrinsics.cy = 1.0;
  v.c2w = Pose::Identity();
  v.c2w(2, 3) = 3.0;
  v.image_u8 = ImageU8(2, 2, 3, 128);
  ds->source = "fuzz:tiny";
  ds->train.push_back(std::move(v));
  return ds;
}

void restore(const std::shared_ptr<const Dataset>& data, const Snapshot& snap) {
  expect_only_pleno_errors("Trainer(dataset, snapshot)", [&] { Trainer trainer(data, snap); });
  expect_only_pleno_errors("model_from_snapshot + render", [&] {
    std::unique_ptr<NerfModel> model = model_from_snapshot(snap);
    RenderOptions ro;
    ro.max_samples_per_ray = 64;
    model->render(data->train[0].intrinsics, data->train[0].c2w, ro);
  });
}

}  // namespace

int snapshot_one_input(const uint8_t* data, size_t size) {
  static const std::shared_ptr<const Dataset> dataset = [] {
    quiet_logs();
    return tiny_dataset();
  }();
  static const std::string path = (scratch_dir("snapshot") / "input.pleno").string();
  // load_snapshot (the file entry point the CLI and viewer use) on the bytes as they are, then
  // with a correct CRC, so mutated sizes and configs get past the checksum.
  for (int pass = 0; pass < 2; ++pass) {
    if (pass == 1) {
      if (size < 16) break;
      std::vector<uint8_t> fixed(data, data + size);
      const uint32_t crc = crc32(fixed.data(), size - 4);
      if (std::memcmp(&crc, data + size - 4, 4) == 0) break;  // already correct: done in pass 0
      std::memcpy(fixed.data() + size - 4, &crc, 4);
      write_bytes(path, fixed.data(), fixed.size());
    } else {
      write_bytes(path, data, size);
    }
    Snapshot snap;
    bool ok = false;
    expect_only_pleno_errors("load_snapshot", [&] {
      snap = load_snapshot(path);
      ok = true;
    });
    if (ok) restore(dataset, snap);
  }
  return 0;
}

}  // namespace pleno::fuzz
