// The script language (ui/script.h, ui/script_verbs.h): parsing, the runner's own verbs, the
// errors it reports with file, line and verb, and the verb tables `--script-help` lists.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "core/util/error.h"
#include "ui/gl.h"
#include "ui/path_editor.h"
#include "ui/script.h"
#include "ui/script_verbs.h"

namespace pleno::ui {
namespace {

TEST(ScriptParse, VerbsArgumentsCommentsAndLineNumbers) {
  const auto actions = parse_script("# a comment\nwait 3\n\n  press  a   # tap\nset share 0.5\n", "t.script");
  ASSERT_EQ(actions.size(), 3u);
  EXPECT_EQ(actions[0].verb, "wait");
  EXPECT_EQ(actions[0].line, 2);
  EXPECT_EQ(actions[0].args, (std::vector<std::string>{"3"}));
  EXPECT_EQ(actions[1].verb, "press");
  EXPECT_EQ(actions[1].line, 4);
  EXPECT_EQ(actions[1].args, (std::vector<std::string>{"a"}));
  EXPECT_EQ(actions[2].line, 5);
  EXPECT_EQ(actions[2].args, (std::vector<std::string>{"share", "0.5"}));
}

TEST(ScriptParse, EmptyScriptIsAnErrorNamingTheFile) {
  try {
    parse_script("# nothing\n\n", "empty.script");
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("empty.script"), std::string::npos) << e.what();
  }
}

TEST(ScriptParse, Arguments) {
  const ScriptAction a = parse_script("x 2.5 on nope", "t").at(0);
  EXPECT_DOUBLE_EQ(a.num(0, 9), 2.5);
  EXPECT_DOUBLE_EQ(a.num(5, 9), 9);  // missing: the fallback
  EXPECT_THROW(a.num(2, 0), Error);
  EXPECT_TRUE(a.flag(1));
  EXPECT_FALSE(a.flag(2));
  EXPECT_EQ(a.arg(7), "");
}

TEST(ScriptKeys, Names) {
  EXPECT_EQ(key_from_name("a"), GLFW_KEY_A);
  EXPECT_EQ(key_from_name("W"), GLFW_KEY_W);
  EXPECT_EQ(key_from_name("7"), GLFW_KEY_7);
  EXPECT_EQ(key_from_name("["), GLFW_KEY_LEFT_BRACKET);
  EXPECT_EQ(key_from_name("escape"), GLFW_KEY_ESCAPE);
  EXPECT_EQ(key_from_name("f12"), GLFW_KEY_F12);
  EXPECT_EQ(key_from_name("f13"), -1);
  EXPECT_EQ(key_from_name("nosuchkey"), -1);
  EXPECT_EQ(key_from_name(""), -1);
}

// A host that records what the runner injects; `ok` is the only verb it knows.
class FakeHost : public ScriptHost {
 public:
  int64_t step = 0;
  bool refined = false;
  bool settled = false;
  std::vector<std::string> log;
  int commands = 0;

  int64_t script_training_step() override { return step; }
  bool script_render_refined() override { return refined; }
  bool script_view_settled() override { return settled; }
  bool script_session_idle() override { return true; }
  void script_mouse(float x, float y) override { log.push_back("mouse " + std::to_string(int(x)) + " " + std::to_string(int(y))); }
  void script_button(int b, bool down) override { log.push_back("button " + std::to_string(b) + (down ? " down" : " up")); }
  void script_wheel(float n) override { log.push_back("wheel " + std::to_string(int(n))); }
  void script_key(int key, bool down) override { log.push_back("key " + std::to_string(key) + (down ? " down" : " up")); }
  Result script_command(const ScriptAction& a, int) override {
    ++commands;
    if (a.verb == "ok") return {};
    return {true, "unknown action"};
  }
};

// Ticks until the script ends (at most `frames`), one frame every 1/60 s.
void run_all(ScriptRunner& r, FakeHost& h, int frames = 1000) {
  double t = 0;
  for (int i = 0; i < frames && !r.finished(); ++i, t += 1.0 / 60) r.tick(h, t);
}

TEST(ScriptRunner, UnknownVerbFailsNamingFileLineAndVerb) {
  ScriptRunner r(parse_script("ok\n\nbogus 1 2\nok\n", "t.script"), "t.script");
  FakeHost h;
  run_all(r, h);
  EXPECT_TRUE(r.finished());  // the script goes on after a failure
  EXPECT_EQ(h.commands, 3);
  ASSERT_EQ(r.failures().size(), 1u);
  EXPECT_EQ(r.failures()[0], "t.script:3: bogus: unknown action");
}

TEST(ScriptRunner, ArgumentErrorsNameTheLine) {
  ScriptRunner r(parse_script("wait x\npress nosuchkey\nhold q many\ndrag 1 2 3 four\nhold zz 2\n", "a.script"),
                 "a.script");
  FakeHost h;
  run_all(r, h);
  ASSERT_EQ(r.failures().size(), 5u);
  EXPECT_EQ(r.failures()[0], "a.script:1: wait: expected a number, got 'x'");
  EXPECT_EQ(r.failures()[1], "a.script:2: press: unknown key 'nosuchkey'");
  EXPECT_EQ(r.failures()[2], "a.script:3: hold: expected a number, got 'many'");
  EXPECT_EQ(r.failures()[3], "a.script:4: drag: expected a number, got 'four'");
  EXPECT_EQ(r.failures()[4], "a.script:5: hold: unknown key 'zz'");
  EXPECT_EQ(h.commands, 0);  // all runner verbs: none reached the host
  EXPECT_TRUE(h.log.empty());  // and none pressed a key
}

TEST(ScriptRunner, WaitStepsTimesOut) {
  ScriptRunner r(parse_script("wait_steps 5 1\n", "w"), "w");
  FakeHost h;
  double t = 0;
  for (int i = 0; i < 30; ++i, t += 0.1) r.tick(h, t);
  EXPECT_TRUE(r.finished());
  ASSERT_EQ(r.failures().size(), 1u);
  EXPECT_EQ(r.failures()[0], "w:1: wait_steps: timed out after 1 s");
}

TEST(ScriptRunner, WaitStepsCountsFromTheActionsStart) {
  ScriptRunner r(parse_script("wait_steps 3\nok\n", "w"), "w");
  FakeHost h;
  h.step = 10;
  r.tick(h, 0);
  h.step = 12;
  r.tick(h, 0.1);
  EXPECT_EQ(h.commands, 0);
  h.step = 13;
  r.tick(h, 0.2);
  EXPECT_EQ(h.commands, 1);  // the wait ended and `ok` ran in the same tick
  EXPECT_TRUE(r.failures().empty());
}

TEST(ScriptRunner, WaitSettledWaitsForTheSettledViewOrTimesOut) {
  ScriptRunner r(parse_script("wait_settled 1\nok\nwait_settled 1\n", "s"), "s");
  FakeHost h;
  h.refined = true;  // refined is not enough
  for (int i = 0; i < 5; ++i) r.tick(h, 0.1 * i);
  EXPECT_EQ(h.commands, 0);
  h.settled = true;
  r.tick(h, 0.5);
  EXPECT_EQ(h.commands, 1);  // `ok` ran in the tick the view settled
  EXPECT_TRUE(r.failures().empty());
  h.settled = false;
  for (int i = 0; i < 30 && !r.finished(); ++i) r.tick(h, 0.6 + 0.1 * i);
  ASSERT_EQ(r.failures().size(), 1u);
  EXPECT_EQ(r.failures()[0], "s:3: wait_settled: timed out after 1 s");
}

TEST(ScriptRunner, WaitCountsFrames) {
  ScriptRunner r(parse_script("wait 3\nok\n", "w"), "w");
  FakeHost h;
  for (int i = 0; i < 3; ++i) {
    r.tick(h, i);
    EXPECT_EQ(h.commands, 0) << i;
  }
  r.tick(h, 3);
  EXPECT_EQ(h.commands, 1);
}

TEST(ScriptRunner, HoldKeepsTheKeyDownThenReleases) {
  ScriptRunner r(parse_script("hold w 2\n", "k"), "k");
  FakeHost h;
  run_all(r, h);
  const std::string down = "key " + std::to_string(GLFW_KEY_W) + " down", up = "key " + std::to_string(GLFW_KEY_W) + " up";
  EXPECT_EQ(h.log, (std::vector<std::string>{down, down, up, up}));
}

TEST(ScriptRunner, DragPressesMovesAndReleases) {
  ScriptRunner r(parse_script("drag 0 0 40 20 right 2\n", "d"), "d");
  FakeHost h;
  run_all(r, h);
  EXPECT_EQ(h.log, (std::vector<std::string>{"mouse 0 0", "button 1 down", "mouse 20 10", "mouse 40 20", "button 1 up"}));
}

TEST(ScriptRunner, ClickAndScroll) {
  ScriptRunner r(parse_script("click 5 6\nscroll 7 8 -2\n", "c"), "c");
  FakeHost h;
  run_all(r, h);
  EXPECT_EQ(h.log, (std::vector<std::string>{"mouse 5 6", "button 0 down", "button 0 up", "mouse 7 8", "wheel -2"}));
}

TEST(ScriptVerbs, LookupFindsEachTablesVerbs) {
  EXPECT_NE(find_script_verb(script_runner_verbs(), "wait_refined"), nullptr);
  EXPECT_EQ(find_script_verb(script_runner_verbs(), "set"), nullptr);  // the viewer's, not the runner's
  EXPECT_EQ(find_script_verb(script_runner_verbs(), "wai"), nullptr);
  EXPECT_NE(find_script_verb(path_script_verbs(), "path_render"), nullptr);
}

TEST(ScriptVerbs, NamesAreUniqueAndEveryVerbHasHelp) {
  std::set<std::string> names;
  for (const ScriptVerbHelp& h : script_verb_help()) {
    EXPECT_TRUE(names.insert(std::string(h.name)).second) << "twice: " << h.name;
    EXPECT_FALSE(h.help.empty()) << h.name;
    EXPECT_EQ(h.name.find(' '), std::string_view::npos) << h.name;
  }
  EXPECT_GT(names.size(), 60u);
  const std::string text = script_help_text();
  for (const std::string& n : names) EXPECT_NE(text.find("  " + n), std::string::npos) << n;
  EXPECT_NE(text.find("set resolution N"), std::string::npos);
}

TEST(ScriptVerbs, EveryVerbTheGuiScriptsUseIsListed) {
  std::set<std::string> known;
  for (const ScriptVerbHelp& h : script_verb_help()) known.insert(std::string(h.name));
  int checked = 0;
  for (const auto& entry : std::filesystem::directory_iterator(std::string(PLENO_SOURCE_DIR) + "/tests/gui")) {
    if (entry.path().extension() != ".script") continue;
    std::ifstream in(entry.path());
    std::stringstream text;
    text << in.rdbuf();
    for (const ScriptAction& a : parse_script(text.str(), entry.path().string())) {
      EXPECT_TRUE(known.count(a.verb)) << entry.path().filename() << ":" << a.line << ": " << a.verb;
      ++checked;
    }
  }
  EXPECT_GT(checked, 100);
}

}  // namespace
}  // namespace pleno::ui
