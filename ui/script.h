#pragma once
// Scripted GUI sessions for headless tests, screenshots and benchmarks. A script is a text file,
// one action per line, '#' starts a comment: a verb and its arguments, separated by spaces.
//
// The verbs are tables (ui/script_verbs.h): the runner's own here in script.cpp (wait, press,
// drag, ...), the viewer's in ui/script_verbs.cpp (set, mode, screenshot, expect_*, quit, ...)
// and the camera-path editor's in ui/path_editor.cpp (path_*, wait_render, expect_render, ...).
// `pleno view --script-help` lists them all with their arguments.
//
// A failed expectation or a host error is recorded and the script goes on; the viewer exits
// with code 1 when any failed. A verb no table knows fails as "unknown action", with the file
// and line, when the script reaches it.
#include <cstdint>
#include <string>
#include <vector>

namespace pleno::ui {

struct ScriptAction {
  int line = 0;
  std::string verb;
  std::vector<std::string> args;

  // Argument i, or "" / `fallback` / false when there is none. num throws Error for text that is
  // not a number (the runner reports it with the file, line and verb).
  std::string arg(size_t i) const { return i < args.size() ? args[i] : std::string(); }
  double num(size_t i, double fallback) const;
  bool flag(size_t i) const { return arg(i) == "1" || arg(i) == "on" || arg(i) == "true"; }
};

// What the runner needs from the viewer.
class ScriptHost {
 public:
  virtual ~ScriptHost() = default;
  virtual int64_t script_training_step() = 0;
  virtual bool script_render_refined() = 0;
  // Training paused, no session command pending, and the view rendered to its last pass.
  virtual bool script_view_settled() = 0;
  virtual bool script_session_idle() = 0;
  // Injected pointer and keys, applied to the next frame's input.
  virtual void script_mouse(float x, float y) = 0;
  virtual void script_button(int button, bool down) = 0;
  virtual void script_wheel(float notches) = 0;
  virtual void script_key(int glfw_key, bool down) = 0;
  // Any other verb; `frame` counts the calls for this action (0 first). Not done: called again
  // next frame (e.g. a screenshot waits for the frame to be drawn).
  struct Result {
    bool done = true;
    std::string error;
  };
  virtual Result script_command(const ScriptAction& action, int frame) = 0;
};

std::vector<ScriptAction> parse_script(const std::string& text, const std::string& name);
int key_from_name(const std::string& name);  // GLFW key code, -1 if unknown

class ScriptRunner {
 public:
  ScriptRunner(std::vector<ScriptAction> actions, std::string name);

  // Advances by one frame: runs actions until one has to wait.
  void tick(ScriptHost& host, double now_seconds);
  bool finished() const { return m_index >= m_actions.size(); }
  const std::vector<std::string>& failures() const { return m_failures; }
  void fail(const ScriptAction& a, const std::string& message);

 private:
  // Returns true when the action is complete.
  bool run(ScriptHost& host, const ScriptAction& a, double now);

  std::vector<ScriptAction> m_actions;
  std::string m_name;
  size_t m_index = 0;
  // Progress of the current action.
  bool m_started = false;
  int m_frames = 0;
  double m_start_time = 0;
  int64_t m_start_step = 0;
  std::vector<std::string> m_failures;
};

// What one of the runner's own verbs sees of the runner (script.cpp's table).
struct ScriptStep {
  ScriptHost& host;
  int frames = 0;          // frames this action has waited so far (0 first)
  double elapsed = 0;      // seconds since the action started
  int64_t start_step = 0;  // training step when it started
};

}  // namespace pleno::ui
