// The render thread itself (ui/render_worker.h), on a small real model: `settled` holds only once
// the submitted request is rendered through its last accumulation pass, and is false from the
// moment a new model or camera is submitted (what a script's wait_settled relies on before it
// compares screenshots).
#include <gtest/gtest.h>

#include <chrono>
#include <memory>
#include <thread>

#include "core/camera/camera_path_generators.h"
#include "core/nerf/field.h"
#include "ui/render_worker.h"

namespace pleno::ui {
namespace {

const Eigen::AlignedBox3d kBox(Eigen::Vector3d::Constant(-1.5), Eigen::Vector3d::Constant(1.5));

std::shared_ptr<const NerfModel> small_model(uint64_t seed) {
  nlohmann::json cfg = default_field_config("ngp");
  cfg["grid"]["log2_hashmap_size"] = 12;
  auto m = std::make_shared<NerfModel>(cfg, kBox, 16);
  m->init_params(seed);
  return m;
}

RenderRequest small_request(std::shared_ptr<const NerfModel> model) {
  RenderRequest r;
  r.model = std::move(model);
  r.intrinsics.width = 40;
  r.intrinsics.height = 30;
  r.intrinsics.fx = r.intrinsics.fy = 40;
  r.intrinsics.cx = 20;
  r.intrinsics.cy = 15;
  r.c2w = look_at_pose({0, 0, 4}, {0, 0, 0}, {0, 1, 0});
  r.accumulate = 3;
  return r;
}

// Polls `ok` for up to 60 s; true when it held.
template <class F>
bool eventually(F ok) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (!ok()) {
    if (std::chrono::steady_clock::now() > end) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  return true;
}

TEST(RenderWorker, SettledMeansTheLastPassOfTheSubmittedModelAndCamera) {
  RenderWorker w;
  const auto a = small_model(1), b = small_model(2);
  EXPECT_FALSE(w.settled(nullptr));  // nothing submitted, nothing rendered
  RenderRequest r = small_request(a);
  w.submit(r);
  EXPECT_FALSE(w.settled(a.get()));  // submitted, not yet rendered
  ASSERT_TRUE(eventually([&] { return w.settled(a.get()); }));
  auto f = w.frame();
  ASSERT_TRUE(f);
  EXPECT_TRUE(f->refined);
  EXPECT_EQ(f->passes, 3);
  EXPECT_EQ(f->downscale, 1.0);
  // Settled: the picture no longer changes.
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_EQ(w.frame()->serial, f->serial);
  EXPECT_FALSE(w.settled(b.get()));  // asked about another model than the submitted one

  // A new model: not settled from the submit on, until its own passes are done.
  r.model = b;
  w.submit(r);
  EXPECT_FALSE(w.settled(b.get()));
  ASSERT_TRUE(eventually([&] { return w.settled(b.get()); }));
  EXPECT_EQ(w.frame()->passes, 3);
  EXPECT_NE(w.frame()->serial, f->serial);

  // A camera change likewise.
  r.c2w = look_at_pose({0, 1, 4}, {0, 0, 0}, {0, 1, 0});
  w.submit(r);
  EXPECT_FALSE(w.settled(b.get()));
  ASSERT_TRUE(eventually([&] { return w.settled(b.get()); }));
  EXPECT_TRUE(w.frame()->c2w.isApprox(r.c2w));
  EXPECT_EQ(w.frame()->passes, 3);
}

}  // namespace
}  // namespace pleno::ui
