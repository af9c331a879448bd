#include "ui/script.h"

#include <algorithm>
#include <cstdio>
#include <sstream>

#include "core/util/error.h"
#include "ui/gl.h"
#include "ui/script_verbs.h"

namespace pleno::ui {

namespace {
constexpr int kDragFrames = 12;

}  // namespace

double ScriptAction::num(size_t i, double fallback) const {
  if (i >= args.size()) return fallback;
  try {
    return std::stod(args[i]);
  } catch (const std::exception&) {
    throw Error("expected a number, got '" + args[i] + "'");
  }
}

std::vector<ScriptAction> parse_script(const std::string& text, const std::string& name) {
  std::vector<ScriptAction> out;
  std::istringstream in(text);
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    if (const size_t hash = line.find('#'); hash != std::string::npos) line.resize(hash);
    std::istringstream words(line);
    ScriptAction a;
    a.line = n;
    if (!(words >> a.verb)) continue;
    for (std::string w; words >> w;) a.args.push_back(w);
    out.push_back(std::move(a));
  }
  if (out.empty()) throw Error(error_text(name, "", "the script has no actions"));
  return out;
}

int key_from_name(const std::string& k) {
  if (k.size() == 1) {
    const char c = k[0];
    if (c >= 'a' && c <= 'z') return GLFW_KEY_A + (c - 'a');
    if (c >= 'A' && c <= 'Z') return GLFW_KEY_A + (c - 'A');
    if (c >= '0' && c <= '9') return GLFW_KEY_0 + (c - '0');
    if (c == '[') return GLFW_KEY_LEFT_BRACKET;
    if (c == ']') return GLFW_KEY_RIGHT_BRACKET;
  }
  if (k == "space") return GLFW_KEY_SPACE;
  if (k == "escape") return GLFW_KEY_ESCAPE;
  if (k == "enter") return GLFW_KEY_ENTER;
  if (k == "tab") return GLFW_KEY_TAB;
  if (k == "left") return GLFW_KEY_LEFT;
  if (k == "right") return GLFW_KEY_RIGHT;
  if (k == "up") return GLFW_KEY_UP;
  if (k == "down") return GLFW_KEY_DOWN;
  if (k == "pageup") return GLFW_KEY_PAGE_UP;
  if (k == "pagedown") return GLFW_KEY_PAGE_DOWN;
  if (k == "shift") return GLFW_KEY_LEFT_SHIFT;
  if (k.size() >= 2 && (k[0] == 'f' || k[0] == 'F')) {
    const int f = std::atoi(k.c_str() + 1);
    if (f >= 1 && f <= 12) return GLFW_KEY_F1 + f - 1;
  }
  return -1;
}

ScriptRunner::ScriptRunner(std::vector<ScriptAction> actions, std::string name)
    : m_actions(std::move(actions)), m_name(std::move(name)) {}

void ScriptRunner::fail(const ScriptAction& a, const std::string& message) {
  const std::string text = m_name + ":" + std::to_string(a.line) + ": " + a.verb + ": " + message;
  std::fprintf(stderr, "pleno view: script: %s\n", text.c_str());
  m_failures.push_back(text);
}

void ScriptRunner::tick(ScriptHost& host, double now) {
  // A bounded number of instant actions per frame keeps the UI drawing between them.
  for (int budget = 0; budget < 16 && !finished(); ++budget) {
    const ScriptAction& a = m_actions[m_index];
    if (!m_started) {
      m_started = true;
      m_frames = 0;
      m_start_time = now;
      m_start_step = host.script_training_step();
    }
    bool done = true;
    try {
      done = run(host, a, now);
    } catch (const std::exception& e) {
      fail(a, e.what());
      done = true;
    }
    if (!done) {
      ++m_frames;
      return;
    }
    ++m_index;
    m_started = false;
  }
}

namespace {

using Result = ScriptHost::Result;

// Done when `ok`; past `timeout` seconds the action fails (and the script goes on).
Result wait_until(const ScriptStep& st, bool ok, double timeout) {
  if (ok) return {};
  if (st.elapsed > timeout) return {true, "timed out after " + std::to_string(int(timeout)) + " s"};
  return {false, ""};
}

// The key named by the first argument; throws for an unknown name.
int key_arg(const ScriptAction& a) {
  const int key = key_from_name(a.arg(0));
  if (key < 0) throw Error("unknown key '" + a.arg(0) + "'");
  return key;
}

// A key down for `frames` frames, then one frame up so the release is seen.
Result key_tap(ScriptStep& st, int key, int frames) {
  if (st.frames < frames) {
    st.host.script_key(key, true);
    return {false, ""};
  }
  st.host.script_key(key, false);
  return {st.frames > frames, ""};
}

// Button `button` pressed at (x0, y0), moved to (x1, y1) over `moves` frames, released.
// Frame 0: move there; 1: press; 2..moves+1: move; then release; then one idle frame.
Result pointer_gesture(ScriptStep& st, int button, float x0, float y0, float x1, float y1, int moves) {
  ScriptHost& host = st.host;
  if (st.frames == 0) host.script_mouse(x0, y0);
  else if (st.frames == 1) host.script_button(button, true);
  else if (st.frames < moves + 2) {
    const float f = float(st.frames - 1) / float(moves);
    host.script_mouse(x0 + (x1 - x0) * f, y0 + (y1 - y0) * f);
  } else if (st.frames == moves + 2) host.script_button(button, false);
  else return {};
  return {false, ""};
}

const ScriptVerb<ScriptStep> kRunnerVerbs[] = {
    {"wait", "N", "N frames (default 1)",
     [](ScriptStep& st, const ScriptAction& a, int) -> Result { return {st.frames >= int(a.num(0, 1)), ""}; }},
    {"wait_seconds", "S", "S seconds (default 1)",
     [](ScriptStep& st, const ScriptAction& a, int) -> Result { return {st.elapsed >= a.num(0, 1), ""}; }},
    {"wait_steps", "N [T]", "until training took N more steps (fails after T seconds, default 120)",
     [](ScriptStep& st, const ScriptAction& a, int) {
       const double timeout = a.num(1, 120);
       return wait_until(st, st.host.script_training_step() - st.start_step >= int64_t(a.num(0, 1)), timeout);
     }},
    {"wait_refined", "[T]", "until the view is rendered at full resolution (fails after T seconds, default 60)",
     [](ScriptStep& st, const ScriptAction& a, int) {
       const double timeout = a.num(0, 60);
       const bool ok = st.frames > 1 && st.host.script_render_refined();
       if (ok)  // the time to a refined view after the camera stopped (bench.script)
         std::printf("pleno view: script: wait_refined: refined after %.2f s\n", st.elapsed);
       return wait_until(st, ok, timeout);
     }},
    {"wait_settled", "[T]",
     "until training is paused and the view is rendered to its last jittered pass, so it no longer changes "
     "(fails after T seconds, default 60)",
     [](ScriptStep& st, const ScriptAction& a, int) {
       return wait_until(st, st.frames > 1 && st.host.script_view_settled(), a.num(0, 60));
     }},
    {"wait_idle", "[T]", "until every queued session command (load, save, train on/off) has run (default 60 s)",
     [](ScriptStep& st, const ScriptAction& a, int) {
       const double timeout = a.num(0, 60);
       return wait_until(st, st.frames > 1 && st.host.script_session_idle(), timeout);
     }},
    {"press", "KEY",
     "one key tap (names: a..z, 0..9, space, escape, enter, tab, left, right, up, down, pageup, pagedown, "
     "shift, [, ], f1..f12)",
     [](ScriptStep& st, const ScriptAction& a, int) { return key_tap(st, key_arg(a), 1); }},
    {"hold", "KEY N", "key held for N frames",
     [](ScriptStep& st, const ScriptAction& a, int) {
       const int key = key_arg(a);  // before the frame count: a bad name is the error shown
       return key_tap(st, key, std::max(1, int(a.num(1, 1))));
     }},
    {"move", "X Y", "pointer to window pixel (X, Y)",
     [](ScriptStep& st, const ScriptAction& a, int) -> Result {
       st.host.script_mouse(float(a.num(0, 0)), float(a.num(1, 0)));
       return {st.frames >= 1, ""};
     }},
    {"click", "X Y", "left click at window pixel (X, Y)",
     [](ScriptStep& st, const ScriptAction& a, int) {
       const float x = float(a.num(0, 0)), y = float(a.num(1, 0));
       return pointer_gesture(st, 0, x, y, x, y, 0);
     }},
    {"drag", "X0 Y0 X1 Y1 [B] [F]", "button B (left, right, middle; default left) dragged over F frames (12)",
     [](ScriptStep& st, const ScriptAction& a, int) {
       const float x0 = float(a.num(0, 0)), y0 = float(a.num(1, 0));
       const int button = a.args.size() > 4 ? (a.args[4] == "right" ? 1 : a.args[4] == "middle" ? 2 : 0) : 0;
       const float x1 = float(a.num(2, x0)), y1 = float(a.num(3, y0));
       return pointer_gesture(st, button, x0, y0, x1, y1, std::max(1, int(a.num(5, kDragFrames))));
     }},
    {"scroll", "X Y N", "N wheel notches (default 1) at window pixel (X, Y)",
     [](ScriptStep& st, const ScriptAction& a, int) -> Result {
       const float x = float(a.num(0, 0)), y = float(a.num(1, 0));
       if (st.frames == 0) {
         st.host.script_mouse(x, y);
         return {false, ""};
       }
       st.host.script_wheel(float(a.num(2, 1)));
       return {};
     }},
};

}  // namespace

std::span<const ScriptVerb<ScriptStep>> script_runner_verbs() { return kRunnerVerbs; }

bool ScriptRunner::run(ScriptHost& host, const ScriptAction& a, double now) {
  ScriptStep st{host, m_frames, now - m_start_time, m_start_step};
  const auto* verb = find_script_verb(script_runner_verbs(), a.verb);
  const ScriptHost::Result r = verb ? verb->run(st, a, m_frames) : host.script_command(a, m_frames);
  if (!r.error.empty()) fail(a, r.error);
  return r.done || !r.error.empty();
}

}  // namespace pleno::ui
