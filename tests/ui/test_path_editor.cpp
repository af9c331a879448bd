// The camera-path editor's edits and actions (ui/path_editor.h) through a fake viewer: keys
// inserted, deleted, moved and retimed in order; the panel's actions; the script's path verbs.
#include <gtest/gtest.h>

#include <cmath>

#include "core/util/error.h"
#include "ui/path_editor.h"

namespace pleno::ui {
namespace {

Pose pose_at(double x) {
  Pose p = Pose::Identity();
  p.col(3) = Eigen::Vector3d(x, 0, 0);
  return p;
}

std::vector<double> times(const PathEditorState& s) {
  std::vector<double> t;
  for (const CameraKey& k : s.path.keys) t.push_back(k.time);
  return t;
}
std::vector<double> xs(const PathEditorState& s) {
  std::vector<double> x;
  for (const CameraKey& k : s.path.keys) x.push_back(k.position.x());
  return x;
}

// Keys at x = 0, 1, 2 and t = 0, 1, 2.
PathEditorState three_keys() {
  PathEditorState s;
  for (int i = 0; i < 3; ++i) path_insert_key(s, pose_at(i), 0.7, -1);
  return s;
}

TEST(PathEditor, InsertAppendsAfterTheLastKeyOrHalfwayAfterTheSelected) {
  PathEditorState s = three_keys();
  EXPECT_EQ(times(s), (std::vector<double>{0, 1, 2}));
  EXPECT_EQ(s.selected, 2);
  EXPECT_EQ(path_insert_key(s, pose_at(9), 0.7, 0), 1);  // after key 0: halfway to key 1
  EXPECT_EQ(times(s), (std::vector<double>{0, 0.5, 1, 2}));
  EXPECT_EQ(xs(s), (std::vector<double>{0, 9, 1, 2}));
  EXPECT_EQ(s.selected, 1);
  s.new_key_seconds = 0.25f;
  EXPECT_EQ(path_insert_key(s, pose_at(7), 0.7, 3), 4);  // after the last: new_key_seconds later
  EXPECT_DOUBLE_EQ(s.path.keys.back().time, 2.25);
}

TEST(PathEditor, EveryEditBumpsTheVersion) {
  PathEditorState s = three_keys();
  uint64_t v = s.version;
  path_move_key(s, 0, +1);
  EXPECT_GT(s.version, v);
  v = s.version;
  path_delete_key(s, 0);
  EXPECT_GT(s.version, v);
  v = s.version;
  path_set_key_time(s, 0, 0.5);
  EXPECT_GT(s.version, v);
}

TEST(PathEditor, DeleteKeepsTheOrderAndSelectsTheNext) {
  PathEditorState s = three_keys();
  path_delete_key(s, 1);
  EXPECT_EQ(xs(s), (std::vector<double>{0, 2}));
  EXPECT_EQ(times(s), (std::vector<double>{0, 2}));
  EXPECT_EQ(s.selected, 1);
  path_delete_key(s, 1);
  EXPECT_EQ(s.selected, 0);
  path_delete_key(s, 0);
  EXPECT_EQ(s.selected, -1);
  EXPECT_THROW(path_delete_key(s, 0), Error);
}

TEST(PathEditor, MoveSwapsCamerasButNotTimes) {
  PathEditorState s = three_keys();
  s.path.keys[0].fov_y = 0.3;
  EXPECT_EQ(path_move_key(s, 0, +1), 1);
  EXPECT_EQ(xs(s), (std::vector<double>{1, 0, 2}));
  EXPECT_EQ(times(s), (std::vector<double>{0, 1, 2}));
  EXPECT_DOUBLE_EQ(s.path.keys[1].fov_y, 0.3);
  EXPECT_EQ(s.selected, 1);
  EXPECT_EQ(path_move_key(s, 1, -1), 0);
  EXPECT_EQ(xs(s), (std::vector<double>{0, 1, 2}));
  // At the ends nothing moves.
  EXPECT_EQ(path_move_key(s, 0, -1), 0);
  EXPECT_EQ(path_move_key(s, 2, +1), 2);
  EXPECT_EQ(xs(s), (std::vector<double>{0, 1, 2}));
}

TEST(PathEditor, KeyTimeMustStayBetweenItsNeighbours) {
  PathEditorState s = three_keys();
  path_set_key_time(s, 1, 1.5);
  EXPECT_EQ(times(s), (std::vector<double>{0, 1.5, 2}));
  EXPECT_THROW(path_set_key_time(s, 1, 2.0), Error);
  EXPECT_THROW(path_set_key_time(s, 1, 0.0), Error);
  EXPECT_THROW(path_set_key_time(s, 1, NAN), Error);
  EXPECT_EQ(times(s), (std::vector<double>{0, 1.5, 2}));  // a refused time leaves the key
  path_set_key_time(s, 2, 10);                              // the last key: only a lower bound
  path_set_key_time(s, 0, -3);
  EXPECT_EQ(times(s), (std::vector<double>{-3, 1.5, 10}));
}

TEST(PathEditor, LoopClosesWithTheMeanSpacing) {
  PathEditorState s = three_keys();
  path_set_loop(s, true);
  EXPECT_TRUE(s.path.loop);
  EXPECT_DOUBLE_EQ(s.loop_gap, 1.0);
  EXPECT_DOUBLE_EQ(s.path.loop_duration, 3.0);
  path_set_key_time(s, 2, 4);  // the loop keeps its gap as the span grows
  EXPECT_DOUBLE_EQ(s.path.loop_duration, 5.0);
}

// Actions with one flag set.
PathEditorActions with(bool PathEditorActions::*flag) {
  PathEditorActions a;
  a.*flag = true;
  return a;
}
PathEditorActions play() {
  PathEditorActions a;
  a.play = true;
  return a;
}

// A viewer with a camera, no dataset, and a render runner that records what it was asked.
class FakeViewer : public PathEditorHost {
 public:
  PathEditorState state;
  CameraController cam;
  bool model = true, running = false;
  int videos = 0, stills = 0, cancels = 0, pauses = 0, shown = 0;
  double clock = 100;

  FakeViewer() { cam.set_home(Eigen::Vector3d(0, 0, 0), 4, Eigen::Vector3d(0, 0, 1)); }
  PathEditorState& path_editor() override { return state; }
  const CameraController& camera() const override { return cam; }
  void show_camera(const Pose& c2w, const Intrinsics& in) override {
    cam.snap_to(c2w, in);
    ++shown;
  }
  const Dataset* dataset() const override { return nullptr; }
  Eigen::Vector3f background() const override { return Eigen::Vector3f(1, 1, 1); }
  bool has_model() const override { return model; }
  bool start_video(RenderJob) override { return ++videos, true; }
  bool start_still(StillJob) override { return ++stills, true; }
  void cancel_render() override { ++cancels; }
  std::shared_ptr<const RenderJobStatus> render_status() const override {
    auto st = std::make_shared<RenderJobStatus>();
    st->running = running;
    return st;
  }
  void pause_training_for_render() override { ++pauses; }
  std::string resolve(const std::string& path) const override { return "/out/" + path; }
  double now_seconds() const override { return clock; }

  // Runs a one-line script action through the path verb table.
  ScriptHost::Result verb(const std::string& line, int frame = 0) {
    const ScriptAction a = parse_script(line, "t.script").at(0);
    const auto* v = find_script_verb(path_script_verbs(), a.verb);
    if (!v) return {true, "no such path verb"};
    return v->run(*this, a, frame);
  }
};

TEST(PathEditorActions, AddKeyTakesTheViewAndGoToKeyShowsIt) {
  FakeViewer v;
  PathEditorActions add;
  add.add_key = true;
  apply_path_actions(v, add);
  ASSERT_EQ(v.state.path.keys.size(), 1u);
  EXPECT_NEAR((v.state.path.keys[0].pose() - v.cam.pose()).norm(), 0, 1e-9);
  EXPECT_EQ(v.state.message, "added key 0");
  v.state.path.keys[0].position = Eigen::Vector3d(7, 0, 0);
  PathEditorActions go;
  go.go_to_key = true;
  apply_path_actions(v, go);
  EXPECT_EQ(v.shown, 1);
  EXPECT_TRUE(v.cam.snapped());
  EXPECT_NEAR((v.cam.pose().col(3) - Eigen::Vector3d(7, 0, 0)).norm(), 0, 1e-12);
}

TEST(PathEditorActions, RenderNeedsAModelAndNoRunningRender) {
  FakeViewer v;
  apply_path_actions(v, with(&PathEditorActions::add_key));
  apply_path_actions(v, with(&PathEditorActions::add_key));
  v.model = false;
  apply_path_actions(v, with(&PathEditorActions::render));
  EXPECT_TRUE(v.state.message_error);
  EXPECT_EQ(v.state.message, "no trained model to render yet");
  v.model = true;
  v.running = true;
  apply_path_actions(v, with(&PathEditorActions::still));
  EXPECT_TRUE(v.state.message_error);
  EXPECT_EQ(v.stills, 0);
  v.running = false;
  apply_path_actions(v, with(&PathEditorActions::render));
  EXPECT_FALSE(v.state.message_error) << v.state.message;
  EXPECT_EQ(v.videos, 1);
  EXPECT_EQ(v.pauses, 1);  // pause_training is on by default
  v.state.render.pause_training = false;
  apply_path_actions(v, with(&PathEditorActions::still));
  EXPECT_EQ(v.stills, 1);
  EXPECT_EQ(v.pauses, 1);
}

TEST(PathEditorActions, PlaybackLoopsOrStopsAtTheEnd) {
  FakeViewer v;
  for (int i = 0; i < 3; ++i) path_insert_key(v.state, pose_at(i), 0.7, -1);
  apply_path_actions(v, play());
  EXPECT_TRUE(v.state.playing);
  EXPECT_TRUE(v.state.preview);
  advance_path_preview(v, 0.2);
  EXPECT_NEAR(v.state.t, 0.2, 1e-12);
  advance_path_preview(v, 5.0);  // a slow frame moves at most 0.25 s
  EXPECT_NEAR(v.state.t, 0.45, 1e-12);
  v.state.t = 1.9;
  advance_path_preview(v, 0.2);  // open path: stops at the end
  EXPECT_DOUBLE_EQ(v.state.t, 2.0);
  EXPECT_FALSE(v.state.playing);
  path_set_loop(v.state, true);  // loop of 3 s
  apply_path_actions(v, play());
  v.state.t = 2.9;
  advance_path_preview(v, 0.2);
  EXPECT_NEAR(v.state.t, 0.1, 1e-9);
  EXPECT_TRUE(v.state.playing);
  // The user drags the camera away: the preview lets go.
  v.cam.unsnap();
  advance_path_preview(v, 0.1);
  EXPECT_FALSE(v.state.preview);
  EXPECT_FALSE(v.state.playing);
}

TEST(PathScriptVerbs, KeysAddSelectMoveAndCheck) {
  FakeViewer v;
  EXPECT_TRUE(v.verb("path_add_key").error.empty());
  v.cam.set_pose(Eigen::Vector3d(1, -3, 0), Eigen::Vector3d(0, 0, 0));
  EXPECT_TRUE(v.verb("path_add_key").error.empty());
  EXPECT_TRUE(v.verb("expect_path_keys 2").error.empty());
  EXPECT_EQ(v.verb("expect_path_keys 3").error, "the path has 2 keys, expected 3");
  EXPECT_TRUE(v.verb("expect_key 1 1 -3 0 1").error.empty());
  EXPECT_EQ(v.verb("path_select 5").error, "no key 5");
  EXPECT_TRUE(v.verb("path_select 1").error.empty());
  EXPECT_TRUE(v.verb("path_move up").error.empty());
  EXPECT_TRUE(v.verb("expect_key 0 1 -3 0 0").error.empty());
  EXPECT_EQ(v.verb("expect_key 1 1 -3 0 1").error.substr(0, 9), "key 1 is ");
  EXPECT_TRUE(v.verb("expect_path_keys 2 open").error.empty());
  EXPECT_EQ(v.verb("expect_path_keys 2 loop").error, "the path is not a loop");
  EXPECT_TRUE(v.verb("path_loop on").error.empty());
  EXPECT_TRUE(v.verb("expect_path_keys 2 loop").error.empty());
}

TEST(PathScriptVerbs, RefusedKeyTimeIsTheEditorsError) {
  FakeViewer v;
  v.verb("path_add_key");
  v.verb("path_add_key");
  v.verb("path_add_key");
  v.verb("path_select 1");
  EXPECT_TRUE(v.verb("path_key_time 5").error.empty());  // the verb goes on; the editor shows why
  EXPECT_TRUE(v.verb("expect_path_error between its neighbours").error.empty());
  EXPECT_EQ(v.verb("expect_path_error nonsense").error.substr(0, 10), "the error ");
  v.verb("path_key_time 1.5");
  EXPECT_EQ(v.verb("expect_path_error x").error, "the editor shows no error");
}

TEST(PathScriptVerbs, ArgumentErrors) {
  FakeViewer v;
  EXPECT_EQ(v.verb("path_generate circle 4").error, "expected orbit, spiral or train");
  EXPECT_THROW(v.verb("path_select one"), Error);  // the runner reports it with the line
  EXPECT_TRUE(v.verb("path_generate orbit 4 2").error.empty());
  EXPECT_TRUE(v.verb("expect_path_keys 4").error.empty());
  EXPECT_EQ(v.state.file, "camera_path.json");
  v.verb("path_save p.json nerfstudio");  // the file name is resolved like every script file
  EXPECT_EQ(v.state.file, "/out/p.json");
}

TEST(PathScriptVerbs, WaitRenderTimesOut) {
  FakeViewer v;
  v.running = true;
  EXPECT_FALSE(v.verb("wait_render 10", 0).done);
  v.clock += 5;
  EXPECT_FALSE(v.verb("wait_render 10", 1).done);
  v.clock += 6;
  EXPECT_EQ(v.verb("wait_render 10", 2).error, "the render is still running after 10 s");
  v.running = false;
  const ScriptHost::Result r = v.verb("wait_render 10", 3);
  EXPECT_TRUE(r.done);
  EXPECT_TRUE(r.error.empty());
}

}  // namespace
}  // namespace pleno::ui
